"""
PNG plots of an analysed bag (matplotlib, Agg canvas: no display, no pyplot state).

Reference vs angle, tracking error, valve command, load pressure, friction torque vs speed
and, for chirp runs, the Bode estimate. Angles are plotted in deg, pressures in MPa.
"""

import math
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
import numpy as np

from .paper import PAPER_TABLE2
from ..core.friction import friction_torque, RAD_TO_DEG

__all__ = ['MAX_POINTS', 'write_plots']

MAX_POINTS = 20000
"""Longer series are thinned by a stride before plotting (the metrics use every sample)."""


def _thin(*arrays):
    n = len(arrays[0])
    step = max(1, int(math.ceil(n / MAX_POINTS)))
    return [np.asarray(a)[::step] for a in arrays]


def _figure(rows=1, height=3.0):
    fig = Figure(figsize=(9.0, height * rows), dpi=100, layout='constrained')
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(rows, 1, i + 1) for i in range(rows)]
    return fig, axes


def _save(fig, path):
    fig.savefig(path, format='png')
    return path


def _title(a, what):
    return f'{a.name}: {what} ({a.profile}, {a.controller})'


def _reference(a, out):
    s = a.series
    sine = a.profile == 'sine' and 'fit_window_s' in a.metrics
    fig, axes = _figure(2 if sine else 1)
    t, r, th = _thin(s['t'], s['r'], s['theta'])
    ax = axes[0]
    ax.plot(t, r * RAD_TO_DEG, label='reference r', lw=1.0)
    ax.plot(t, th * RAD_TO_DEG, label='angle theta', lw=1.0, ls='--')
    ax.set_xlabel('time [s]')
    ax.set_ylabel('angle [deg]')
    ax.set_title(_title(a, 'reference and angle'))
    ax.legend(loc='best')
    ax.grid(True, alpha=0.3)
    if sine:
        f = a.metrics['frequency_hz']
        t1 = a.metrics['fit_window_s'][1]
        keep = s['t'] >= t1 - 3.0 / f
        ax = axes[1]
        ax.plot(s['t'][keep], s['r'][keep] * RAD_TO_DEG, label='reference r')
        ax.plot(s['t'][keep], s['theta'][keep] * RAD_TO_DEG, label='angle theta', ls='--')
        ax.set_xlabel('time [s]')
        ax.set_ylabel('angle [deg]')
        if a.metrics.get('valid', True):
            ax.set_title(f'last 3 periods at {f:g} Hz: amplitude error '
                         f'{a.metrics["amplitude_error_pct"]:+.2f} %, phase error '
                         f'{a.metrics["phase_error_deg"]:+.3f} deg')
        else:
            ax.set_title(f'last 3 periods at {f:g} Hz: {a.metrics["status"]}')
        ax.legend(loc='best')
        ax.grid(True, alpha=0.3)
    return _save(fig, out / 'reference.png')


def _simple(a, out, file, key, scale, ylabel, what, t_key='t', lines=()):
    s = a.series
    fig, (ax,) = _figure(1)
    t, y = _thin(s[t_key], s[key])
    ax.plot(t, y * scale, lw=1.0)
    for level, label in lines:
        ax.axhline(level, color='r', lw=0.8, ls=':', label=label)
    if lines:
        ax.legend(loc='best')
    ax.set_xlabel('time [s]')
    ax.set_ylabel(ylabel)
    ax.set_title(_title(a, what))
    ax.grid(True, alpha=0.3)
    return _save(fig, out / file)


def _friction(a, out):
    s = a.series
    speed, tf = s['friction_speed'], s['friction_torque']
    fig, (ax,) = _figure(1, 4.0)
    q = speed * RAD_TO_DEG
    qs, ts = _thin(q, tf)
    ax.plot(qs, ts, '.', ms=1.5, alpha=0.4, label=f'estimate ({a.sources.get("friction")})')
    if q.size > 20:
        edges = np.linspace(np.nanmin(q), np.nanmax(q), 41)
        idx = np.digitize(q, edges)
        centres, med = [], []
        for i in range(1, edges.size):
            sel = idx == i
            if np.count_nonzero(sel) >= 5:
                centres.append(0.5 * (edges[i - 1] + edges[i]))
                med.append(float(np.median(tf[sel])))
        ax.plot(centres, med, 'k-', lw=1.5, label='binned median of the estimate')
    lo, hi = float(np.nanmin(q)), float(np.nanmax(q))
    if hi - lo < 1e-12:
        lo, hi = lo - 1.0, hi + 1.0
    grid = np.linspace(lo, hi, 801)
    model = friction_torque(grid / RAD_TO_DEG, a.experiment.plant.friction)
    ax.plot(grid, model, 'r--', lw=1.2, label='model (seed eq. 8, plant configuration)')
    pts = np.array(PAPER_TABLE2)
    inside = (pts[:, 0] >= lo) & (pts[:, 0] <= hi)
    if np.any(inside):
        ax.plot(pts[inside, 0], pts[inside, 1], 'gs', ms=5, label='paper Table 2')
    ax.set_xlabel('speed [deg/s]')
    ax.set_ylabel('friction torque [N*m]')
    ax.set_title(_title(a, 'friction torque vs speed'))
    ax.legend(loc='best', fontsize=8)
    ax.grid(True, alpha=0.3)
    return _save(fig, out / 'friction.png')


def _bode(a, out):
    b = a.metrics['bode']
    f = np.asarray(b['frequency_hz'])
    fig, (ax1, ax2) = _figure(2)
    ax1.semilogx(f, b['magnitude_db'])
    ax1.axhline(-3.0, color='r', ls=':', lw=0.8, label='-3 dB')
    for level in (20 * math.log10(0.9), 20 * math.log10(1.1)):
        ax1.axhline(level, color='g', ls='--', lw=0.8)
    ax1.set_ylabel('|theta / r| [dB]')
    ax1.set_title(_title(a, 'Bode estimate (H1, Welch)') + '; green: double-ten band')
    ax2.semilogx(f, b['phase_deg'])
    ax2.axhline(-10.0, color='g', ls='--', lw=0.8, label='-10 deg')
    ax2.set_ylabel('phase [deg]')
    ax2.set_xlabel('frequency [Hz]')
    env = a.metrics.get('envelope_hz')
    for ax in (ax1, ax2):
        if env and f.size and f[0] <= env <= f[-1]:
            ax.axvline(env, color='k', ls=':', lw=0.8, label=f'plant envelope {env:.1f} Hz')
        ax.grid(True, which='both', alpha=0.3)
        ax.legend(loc='best', fontsize=8)
    return _save(fig, out / 'bode.png')


def write_plots(analysis, out_dir):
    """
    Write the PNG plots of one :class:`BagAnalysis` into ``out_dir``.

    Returns
    -------
    dict
        Plot name -> path of every file written (``reference``, ``error``, ``command``,
        ``pressure``, ``friction``, ``bode``; a plot whose data is missing is left out).

    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    s = analysis.series
    written = {}
    if 'r' in s:
        written['reference'] = _reference(analysis, out)
        written['error'] = _simple(analysis, out, 'error.png', 'error', RAD_TO_DEG,
                                   'e = r - theta [deg]', 'tracking error')
    if 'u' in s and len(s['u']):
        lim = analysis.experiment.plant.hydraulics.command_limit
        written['command'] = _simple(analysis, out, 'command.png', 'u', 1.0, 'u [V]',
                                     'valve command', t_key='t_u',
                                     lines=((lim, f'+-u_max = {lim:g} V'), (-lim, None)))
    if np.any(np.isfinite(s['p_load'])):
        ps = analysis.experiment.plant.hydraulics.supply_pressure * 1e-6
        written['pressure'] = _simple(analysis, out, 'pressure.png', 'p_load', 1e-6,
                                      'p_L = effort / D_m [MPa]', 'load pressure',
                                      lines=((ps, f'+-P_s = {ps:g} MPa'), (-ps, None)))
    if 'friction_torque' in s and len(s['friction_torque']):
        written['friction'] = _friction(analysis, out)
    if analysis.profile == 'chirp' and analysis.metrics.get('bode', {}).get('frequency_hz'):
        written['bode'] = _bode(analysis, out)
    return written
