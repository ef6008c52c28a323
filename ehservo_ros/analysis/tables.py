"""
Markdown tables of analysed bags: Table 4 (sines), Table 5 (ramps), bandwidths, comparison.

The paper's numbers (``paper.py``) are printed beside the project's, in columns labelled
``paper``; the paper gives one PID and one SMC column, so every project controller whose
kind starts with ``pid`` is set beside the paper's PID and every ``smc*`` beside its SMC.
"""

import math

from .paper import (PAPER, PAPER_DOUBLE_TEN_HZ, paper_family, PAPER_RAMP_CREEP, PAPER_TABLE4,
                    PAPER_TABLE5)
from ..core.metrics import double_ten

__all__ = [
    'format_table4',
    'format_table5',
    'format_bandwidth',
    'format_steps',
    'format_setpoints',
    'format_chirps',
    'format_comparison',
    'format_reproduction',
    'double_ten_bandwidths',
]


def _num(value, fmt='{:.3f}'):
    if value is None:
        return '-'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, float) and not math.isfinite(value):
        return '-'
    if isinstance(value, (int, float)):
        return fmt.format(value)
    return str(value)


def _table(header, rows):
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '|'.join(' --- ' for _ in header) + '|']
    lines += ['| ' + ' | '.join(str(c) for c in row) + ' |' for row in rows]
    return '\n'.join(lines)


def _paper_row(frequency):
    for f, row in PAPER_TABLE4.items():
        if abs(f - frequency) < 0.05:
            return f, row
    return None, None


def _sines(analyses):
    return [a for a in analyses if a.profile == 'sine' and 'amplitude_error_pct' in a.metrics]


def format_table4(analyses):
    """
    Return the Table-4 style markdown table of the sine runs among ``analyses``.

    One row per run (sorted by frequency, then controller): frequency, controller, amplitude
    error %, phase error deg, double ten, and the paper's values for the same frequency and
    controller family (its phase errors are magnitudes).
    """
    rows = []
    for a in sorted(_sines(analyses), key=lambda a: (a.metrics['frequency_hz'], a.controller)):
        m = a.metrics
        fam = paper_family(a.controller)
        f_paper, prow = _paper_row(m['frequency_hz'])
        p_amp = p_ph = p_dt = '-'
        if prow is not None and fam in prow:
            amp, ph = prow[fam]
            p_amp, p_ph = f'{amp:.1f}', f'{ph:.3f}'
            p_dt = 'yes' if double_ten(amp, ph) else 'no'
        rows.append([f'{m["frequency_hz"]:.2f}', a.controller, _num(m.get('amplitude_deg')),
                     _num(m['amplitude_error_pct'], '{:+.2f}'), p_amp,
                     _num(m['phase_error_deg'], '{:+.3f}'), p_ph,
                     _pass_text(m), p_dt, _num(m.get('distortion_pct'), '{:.2f}'),
                     m.get('status', 'ok'), a.name])
    if not rows:
        return ''
    header = ['f [Hz]', 'controller', 'A [deg]', 'amplitude error %', 'paper %',
              'phase error deg', 'paper magnitude deg', 'double ten', 'paper', 'distortion %',
              'run', 'bag']
    return (f'Table 4 style: sine tracking (paper: {PAPER}, Table 4, 1 deg; its PID column '
            'beside pid*, its SMC column beside smc*; a phase lag is negative here; a run '
            'passes when |amplitude error| < 10 % and |phase error| < 10 deg and its output is '
            'a sine, fit residual < 10 % of the amplitude, as core/sweep.py)\n\n'
            + _table(header, rows))


def _passes(m):
    return bool(m.get('passes', m['double_ten']))


def _pass_text(m):
    if not m.get('valid', True):
        return 'no (invalid run)'
    if m['double_ten'] and not _passes(m):
        return 'no (distorted)'
    return _num(_passes(m))


def double_ten_bandwidths(analyses):
    """
    Return ``{(controller, amplitude_deg): (bandwidth_hz, tested_frequencies)}`` from sine runs.

    The double-ten bandwidth at an amplitude is the highest tested frequency such that every
    tested frequency up to it passes (reference-plant.md sec. 6); 0.0 when the lowest fails.
    """
    return {key: (bw, freqs) for key, (bw, freqs, _) in _bandwidths(analyses).items()}


def _bandwidths(analyses):
    groups, envelopes = {}, {}
    for a in _sines(analyses):
        key = (a.controller, round(a.metrics.get('amplitude_deg', float('nan')), 3))
        groups.setdefault(key, []).append((a.metrics['frequency_hz'], _passes(a.metrics)))
        envelopes.setdefault(key, a.metrics.get('envelope_hz'))
    out = {}
    for key, runs in groups.items():
        runs.sort()
        bw = 0.0
        for f, ok in runs:
            if not ok:
                break
            bw = f
        out[key] = (bw, [f for f, _ in runs], envelopes[key])
    return out


def format_bandwidth(analyses):
    """Return the double-ten bandwidth per controller, beside the paper's and the envelope."""
    bws = _bandwidths(analyses)
    if not bws:
        return ''
    rows = []
    for (ctrl, amp), (bw, freqs, env) in sorted(bws.items()):
        fam = paper_family(ctrl)
        paper = PAPER_DOUBLE_TEN_HZ.get(fam) if fam else None
        tested = ', '.join(f'{f:g}' for f in freqs)
        rows.append([ctrl, _num(amp), _num(bw, '{:g}'), tested,
                     _num(paper, '{:g}') if amp == amp and abs(amp - 1.0) < 1e-3 else '-',
                     _num(env, '{:.1f}')])
    header = ['controller', 'A [deg]', 'double-ten bandwidth [Hz]', 'tested [Hz]',
              'paper [Hz]', 'plant envelope [Hz]']
    return ('Double-ten bandwidth (highest tested f with every tested f up to it passing; '
            'paper: its headline; envelope: highest f the valve carries at that amplitude on '
            "the bag's plant, core/envelope.py, not the paper's)\n\n"
            + _table(header, rows))


def format_table5(analyses):
    """
    Return the Table-5 style markdown table of the ramp runs among ``analyses``.

    Metrics in rad and in deg (the paper does not state its unit), creep, and the paper's PID
    and SMC columns.
    """
    ramps = sorted([a for a in analyses if a.profile == 'ramp' and 'mse' in a.metrics],
                   key=lambda a: a.controller)
    if not ramps:
        return ''
    header = ['metric', 'unit'] + [f'{a.controller} ({a.name})' for a in ramps] \
        + ['paper PID', 'paper SMC']
    rows = []
    for key, label in (('mse', 'MSE'), ('mae', 'MAE'), ('rmse', 'RMSE'), ('mape', 'MAPE')):
        for unit in ('rad', 'deg'):
            u = {'rad': 'rad', 'deg': 'deg'}[unit]
            if key == 'mse':
                u += '^2'
            if key == 'mape':
                u = '-'
                if unit == 'deg':
                    continue
            vals = [a.metrics[key] if unit == 'rad' else (a.metrics['deg'] or {}).get(key)
                    for a in ramps]
            rows.append([label, u] + [_num(v, '{:.4e}') for v in vals]
                        + [_num(PAPER_TABLE5['PID'][key], '{:.4e}'),
                           _num(PAPER_TABLE5['SMC'][key], '{:.4e}')])
    rows.append(['run', '-'] + [a.metrics.get('status', 'ok') for a in ramps] + ['-', '-'])
    rows.append(['creep', '-'] + [_num(a.metrics.get('creep')) for a in ramps]
                + [_num(PAPER_RAMP_CREEP['PID']), _num(PAPER_RAMP_CREEP['SMC'])])
    rows.append(['ramp speed', 'deg/s'] + [_num(a.metrics.get('rate_deg_s'), '{:.4g}')
                                           for a in ramps] + ['0.001', '0.001'])
    return (f'Table 5 style: ramp tracking (paper: {PAPER}, Table 5, unit not stated; '
            'MAPE over |r| > 10 % of its peak, a fraction)\n\n' + _table(header, rows))


def _ms(seconds):
    return None if seconds is None else seconds * 1e3


def format_steps(analyses):
    """Return a table of the step runs (rise, overshoot, settling)."""
    steps = [a for a in analyses if a.profile == 'step' and 'overshoot_pct' in a.metrics]
    if not steps:
        return ''
    rows = [[a.name, a.controller, _num(a.metrics['step_rad'] * 180.0 / math.pi),
             _num(_ms(a.metrics['rise_time_s']), '{:.1f}'),
             _num(a.metrics['overshoot_pct'], '{:.2f}'),
             _num(_ms(a.metrics['settling_time_s']), '{:.1f}')] for a in steps]
    return 'Step response\n\n' + _table(
        ['bag', 'controller', 'step [deg]', 'rise 10-90 % [ms]', 'overshoot %',
         'settling 2 % [ms]'], rows)


def format_setpoints(analyses):
    """Return a table of the setpoint runs (moves to topic-driven targets)."""
    runs = [a for a in analyses if a.profile == 'setpoint' and 'targets_rad' in a.metrics]
    if not runs:
        return ''

    def deg(value):
        return None if value is None else value * 180.0 / math.pi

    rows = [[a.name if a.metrics.get('status', 'ok') == 'ok'
             else f'{a.name} ({a.metrics["status"]})', a.controller,
             str(len(a.metrics['targets_rad'])),
             ', '.join(f'{deg(v):.4g}' for v in a.metrics['targets_rad']),
             _num(a.metrics.get('max_overshoot_pct'), '{:.3f}'),
             _num(_ms(a.metrics.get('max_settling_time_s')), '{:.1f}'),
             _num(deg(a.metrics.get('rms_error_rad')), '{:.4e}'),
             _num(deg(a.metrics.get('final_error_rad')), '{:+.3e}')] for a in runs]
    return 'Setpoint runs: each move as a step to its target\n\n' + _table(
        ['bag', 'controller', 'moves', 'targets [deg]', 'worst overshoot %',
         'worst settling 2 % [ms]', 'RMS error [deg]', 'final error [deg]'], rows)


def format_chirps(analyses):
    """Return a table of the chirp runs (-3 dB bandwidth, double-ten edge from the Bode)."""
    chirps = [a for a in analyses if a.profile == 'chirp' and 'f1_hz' in a.metrics]
    if not chirps:
        return ''
    rows = []
    for a in chirps:
        m = a.metrics
        env = m.get('envelope_hz')
        rows.append([a.name, a.controller, _num(m.get('amplitude_deg')),
                     f'{m["f0_hz"]:.3g}-{m["f1_hz"]:.3g}',
                     _num(m.get('bandwidth_3db_hz'), '{:.2f}') if m.get('bandwidth_3db_hz')
                     is not None else f'> {m["f1_hz"]:.3g}',
                     _num(m.get('double_ten_edge_hz'), '{:.2f}'), _num(env, '{:.1f}')])
    return 'Chirp runs: Bode estimate\n\n' + _table(
        ['bag', 'controller', 'A [deg]', 'band [Hz]', '-3 dB [Hz]', 'double-ten edge [Hz]',
         'plant envelope [Hz]'], rows)


_COMPARE = (
    ('profile', None), ('status', None), ('frequency_hz', '{:g}'),
    ('amplitude_error_pct', '{:+.3f}'),
    ('phase_error_deg', '{:+.3f}'), ('double_ten', None), ('distortion_pct', '{:.2f}'),
    ('passes', None), ('saturated_pct', '{:.2f}'), ('rate_deg_s', '{:.4g}'),
    ('mse', '{:.4e}'), ('mae', '{:.4e}'), ('rmse', '{:.4e}'), ('mape', '{:.4e}'),
    ('unit', None), ('creep', None), ('rise_time_s', '{:.4f}'), ('overshoot_pct', '{:.2f}'),
    ('settling_time_s', '{:.4f}'), ('max_overshoot_pct', '{:.3f}'),
    ('max_settling_time_s', '{:.4f}'), ('rms_error_rad', '{:.4e}'),
    ('bandwidth_3db_hz', '{:.2f}'),
    ('double_ten_edge_hz', '{:.2f}'), ('max_abs_error_deg', '{:.4e}'),
    ('peak_command_v', '{:.3f}'), ('command_saturation_pct', '{:.2f}'),
    ('peak_load_pressure_mpa', '{:.3f}'), ('duration_s', '{:.3f}'), ('samples', '{:d}'),
)


def format_comparison(analyses):
    """Return the bags side by side: one column per bag, one row per metric any of them has."""
    if not analyses:
        return ''
    header = ['metric'] + [a.name for a in analyses]
    rows = [['controller'] + [a.controller for a in analyses]]
    for key, fmt in _COMPARE:
        vals = [a.profile if key == 'profile' else a.metrics.get(key) for a in analyses]
        if all(v is None for v in vals):
            continue
        rows.append([key] + [_num(v, fmt) if fmt else _num(v) for v in vals])
    return _table(header, rows)


def _seed_cell(frequency, family):
    from ..core.seed_machine import SEED_TABLE4
    for f, row in SEED_TABLE4.items():
        if abs(f - frequency) < 0.05 and family in row:
            return row[family]
    return None


def format_reproduction(analyses, *, title="The seed's machine"):
    """
    Return Table 4 and Table 5 of ``analyses`` beside the seed's, with per-cell differences.

    The seed's values are signed as :data:`~ehservo_ros.core.seed_machine.SEED_TABLE4` reads
    them (PID overshoots, SMC decays, both lag); the difference is ours - seed. The headline
    gives each controller's double-ten bandwidth over the tested frequencies beside the
    seed's (SMC 15 Hz, PID 13 Hz). A tripped or invalid run shows its status and no numbers.
    """
    rows = []
    for a in sorted(_sines(analyses), key=lambda a: (a.metrics['frequency_hz'], a.controller)):
        m = a.metrics
        fam = paper_family(a.controller)
        seed = _seed_cell(m['frequency_hz'], fam) if fam else None
        amp, ph = m.get('amplitude_error_pct'), m.get('phase_error_deg')
        s_amp = s_ph = d_amp = d_ph = s_dt = '-'
        if seed is not None:
            s_amp, s_ph = f'{seed[0]:+.1f}', f'{seed[1]:+.3f}'
            s_dt = 'yes' if double_ten(*seed) else 'no'
            if amp is not None and ph is not None:
                d_amp, d_ph = f'{amp - seed[0]:+.2f}', f'{ph - seed[1]:+.2f}'
        rows.append([f'{m["frequency_hz"]:g}', a.controller, _num(amp, '{:+.2f}'), s_amp,
                     d_amp, _num(ph, '{:+.3f}'), s_ph, d_ph, _pass_text(m), s_dt,
                     m.get('status', 'ok')])
    parts = []
    if rows:
        parts.append(f'{title}: Table 4 (1 deg sines) beside the seed (signed: PID overshoots, '
                     'SMC decays, both lag; diff = ours - seed)\n\n' + _table(
                         ['f [Hz]', 'controller', 'amplitude error %', 'seed %', 'diff',
                          'phase error deg', 'seed deg', 'diff', 'double ten', 'seed',
                          'run'], rows))
        lines = []
        for (ctrl, amp_deg), (bw, freqs, _) in sorted(_bandwidths(analyses).items()):
            fam = paper_family(ctrl)
            seed = PAPER_DOUBLE_TEN_HZ.get(fam) if fam else None
            lines.append(f'- {ctrl}: double ten up to **{bw:g} Hz** (tested '
                         f'{", ".join(f"{f:g}" for f in freqs)} Hz); seed '
                         f'{fam or "-"}: {_num(seed, "{:g}")} Hz')
        parts.append(f'{title}: double-ten headline (seed: SMC to 15 Hz, PID to 13 Hz)\n\n'
                     + '\n'.join(lines))
    ramps = sorted([a for a in analyses if a.profile == 'ramp' and 'mse' in a.metrics],
                   key=lambda a: a.controller)
    if ramps:
        rows = []
        for a in ramps:
            fam = paper_family(a.controller)
            seed = PAPER_TABLE5.get(fam, {}) if fam else {}
            deg = a.metrics.get('deg') or {}
            for key, label in (('mse', 'MSE'), ('mae', 'MAE'), ('rmse', 'RMSE'),
                               ('mape', 'MAPE')):
                ours_rad, ours_deg, s = a.metrics.get(key), deg.get(key), seed.get(key)
                ratio_rad = ours_rad / s if ours_rad is not None and s else None
                ratio_deg = ours_deg / s if ours_deg is not None and s else None
                rows.append([a.controller, label, _num(ours_rad, '{:.4e}'),
                             _num(ours_deg, '{:.4e}'), _num(s, '{:.4e}'),
                             _num(ratio_rad, '{:.3g}'), _num(ratio_deg, '{:.3g}'),
                             a.metrics.get('status', 'ok')])
        parts.append(f'{title}: Table 5 (0.001 deg/s ramp) beside the seed (ours in rad and '
                     'in deg, MSE in unit^2, MAPE a fraction; ratio = ours / seed)\n\n'
                     + _table(['controller', 'metric', 'rad', 'deg', 'seed', 'ratio (rad)',
                               'ratio (deg)', 'run'], rows))
    return '\n\n'.join(parts)
