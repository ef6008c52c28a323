"""
Metrics of one recorded run, from the bag alone.

:func:`analyze_bag` reads a bag, puts reference and joint states on one time base, detects
the experiment and computes the control core's metrics for it (``core/metrics.py``): amplitude
and phase error and double ten for sines, MSE/MAE/RMSE/MAPE (rad and deg) and creep for ramps,
rise/overshoot/settling for steps, and a Bode estimate for chirps. It also derives what a
control engineer looks at next to them: load pressure ``p_L = effort / D_m`` and the friction
torque from the torque balance ``T_f = D_m p_L - J alpha - B omega - T_L``.
"""

from dataclasses import dataclass, field
import math
from pathlib import Path

import numpy as np
from scipy import signal as sps

from .bagdata import read_bag
from .detect import detect_experiment
from ..core.envelope import frequency_limit
from ..core.experiment import SETPOINT
from ..core.friction import friction_torque, RAD_TO_DEG
from ..core.metrics import (creep_metrics, double_ten, ramp_metrics, step_metrics,
                            tracking_error_at)
from ..core.signals import make_signal

__all__ = [
    'BagAnalysis',
    'analyze_bag',
    'analyze_bags',
    'bode_estimate',
    'friction_estimate',
    'invalidate',
    'run_trip',
]


@dataclass
class BagAnalysis:
    """
    The analysis of one bag.

    Attributes
    ----------
    bag : str
        Path of the bag.
    name : str
        Its name (folder name or file stem).
    controller, profile : str
        Detected controller kind and reference profile (``'unknown'`` when not found).
    params : dict
        Profile parameters (rad, Hz, s).
    sources : dict
        How profile, controller, plant and reference were found.
    metrics : dict
        Metric name -> value (JSON-ready: floats, ints, bools, str, lists, dicts).
    notes : list of str
        Warnings (truncated bag, undecoded messages, metric that could not be computed).
    series : dict
        The aligned arrays behind the metrics and plots: ``t`` [s from the first joint
        state], ``r``, ``theta`` [rad], ``error`` = r - theta [rad], ``omega`` [rad/s],
        ``effort`` [N*m], ``p_load`` [Pa], ``t_u``/``u`` [s, V], ``friction_speed`` [rad/s]
        and ``friction_torque`` [N*m].
    experiment : Experiment
        The full detection result (plant parameters included).

    """

    bag: str
    name: str
    controller: str
    profile: str
    params: dict
    sources: dict
    metrics: dict
    notes: list = field(default_factory=list)
    series: dict = field(default_factory=dict, repr=False)
    experiment: object = field(default=None, repr=False)

    def to_dict(self):
        """Return the JSON object of this bag: ``bag``, ``controller``, ``profile``, metrics."""
        out = {'bag': self.bag, 'name': self.name, 'controller': self.controller,
               'profile': self.profile, 'params': _jsonable(self.params),
               'detection': dict(self.sources)}
        out.update(_jsonable(self.metrics))
        out['notes'] = list(self.notes)
        return out


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        value = float(obj)
        return value if math.isfinite(value) else None
    return obj


def _uniform(t):
    dt = np.diff(t)
    return dt.size > 0 and float(np.max(dt) - np.min(dt)) <= 1e-6 * float(np.median(dt))


def bode_estimate(t, r, y, *, f_min, f_max, resolution=0.25):
    """
    Estimate the frequency response ``Y/R`` of a chirp run (H1 estimator, Welch averaging).

    Parameters
    ----------
    t : numpy.ndarray
        Uniform sample times [s].
    r, y : numpy.ndarray
        Reference and output angle.
    f_min, f_max : float
        Band swept by the chirp [Hz]; only frequencies inside it are returned.
    resolution : float
        Frequency resolution [Hz] (sets the Welch segment length, capped by the data).

    Returns
    -------
    dict
        ``frequency_hz``, ``magnitude`` (ratio), ``magnitude_db``, ``phase_deg`` (unwrapped,
        a lag negative) and ``coherence``, as lists.

    """
    dt = float(np.median(np.diff(t)))
    fs = 1.0 / dt
    nper = min(r.size, int(2 ** math.ceil(math.log2(fs / resolution))))
    rr, yy = r - np.mean(r), y - np.mean(y)
    # Welch drops an incomplete last segment, i.e. the end of the sweep: average the spectra
    # of segments laid from the start and of segments laid from the end (H1 stays a ratio of
    # averaged spectra, so counting middle segments twice only weights them).
    step = nper // 2
    tail = rr.size - ((rr.size - nper) // step) * step - nper if rr.size > nper else 0
    prr = pry = pyy = 0.0
    for sl in (slice(0, rr.size), slice(tail, rr.size)):
        f, a = sps.welch(rr[sl], fs, nperseg=nper)
        _, b = sps.csd(rr[sl], yy[sl], fs, nperseg=nper)
        _, c = sps.welch(yy[sl], fs, nperseg=nper)
        prr, pry, pyy = prr + a, pry + b, pyy + c
        if tail == 0:
            break
    coh = np.abs(pry) ** 2 / np.maximum(prr * pyy, 1e-300)
    band = (f >= f_min) & (f <= f_max) & (prr > 1e-6 * np.max(prr))
    h = pry[band] / prr[band]
    mag = np.abs(h)
    phase = np.degrees(np.unwrap(np.angle(h)))
    return {'frequency_hz': f[band].tolist(), 'magnitude': mag.tolist(),
            'magnitude_db': (20.0 * np.log10(np.maximum(mag, 1e-300))).tolist(),
            'phase_deg': phase.tolist(), 'coherence': coh[band].tolist()}


MIN_COHERENCE = 0.9
"""Bode points with a lower coherence (start-up transient, noise) do not set the edges."""


def _bode_edges(bode):
    """
    Return (-3 dB bandwidth, highest f with double ten met at every f up to it).

    Only the points with coherence >= :data:`MIN_COHERENCE` count.
    """
    good = np.asarray(bode['coherence']) >= MIN_COHERENCE
    f = np.asarray(bode['frequency_hz'])[good]
    mag = np.asarray(bode['magnitude'])[good]
    ph = np.asarray(bode['phase_deg'])[good]
    below = np.flatnonzero(20.0 * np.log10(np.maximum(mag, 1e-300)) < -3.0)
    bw3 = float(f[below[0]]) if below.size else None
    ok = double_ten(100.0 * (mag - 1.0), ph) if f.size else np.array([], bool)
    fails = np.flatnonzero(~np.asarray(ok, bool))
    if f.size == 0:
        edge = None
    elif fails.size == 0:
        edge = float(f[-1])
    elif fails[0] == 0:
        edge = 0.0
    else:
        edge = float(f[fails[0] - 1])
    return bw3, edge


def friction_estimate(t, omega, effort, plant, *, load=None, accel_max=None):
    """
    Estimate the friction torque from the torque balance (reference-plant.md sec. 1).

    ``T_f = D_m p_L - J_t alpha - B_m omega - T_L``, with ``D_m p_L`` the recorded effort and
    ``alpha`` the numerical derivative of the recorded speed.

    Parameters
    ----------
    t, omega, effort : numpy.ndarray
        Times [s], speed [rad/s], hydraulic torque [N*m].
    plant : PlantParams
        Inertia and viscous damping.
    load : numpy.ndarray, optional
        Load torque T_L at ``t`` [N*m].
    accel_max : float, optional
        Keep only the samples with ``|alpha| <= accel_max`` [rad/s^2] (steady speed).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        Speeds [rad/s] and friction torques [N*m] of the kept samples.

    """
    hyd = plant.hydraulics
    alpha = np.gradient(omega, t)
    tf = effort - hyd.inertia * alpha - hyd.viscous_damping * omega
    if load is not None:
        tf = tf - load
    keep = np.isfinite(tf)
    if accel_max is not None:
        keep &= np.abs(alpha) <= accel_max
    return omega[keep], tf[keep]


def _series(data):
    """Return the joint states' times [ns] and fields, repeated stamps dropped."""
    js = data.series['joint_states']
    keep = np.concatenate([[True], np.diff(js.t_ns) > 0])
    return js.t_ns[keep], {k: v[keep] for k, v in js.fields.items()}


def _load_torque(plant, t):
    load = plant.load
    if load.constant == 0.0 and load.sine_amplitude == 0.0:
        return None
    w = 2.0 * math.pi * load.sine_frequency
    return load.constant + load.sine_amplitude * np.sin(w * t)


OUTPUT_STOPPED_PCT = 1.0
"""A sine run whose output amplitude is under this % of the reference's did not track at all
(the plant stopped): its phase is undefined and the run is marked invalid."""

# metrics that mean nothing once a run tripped (issue 13.3): left empty, never a number
_TRACKING_KEYS = ('amplitude_error_pct', 'phase_error_deg', 'distortion_pct', 'saturated_pct',
                  'mse', 'mae', 'rmse', 'mape', 'max_abs_error', 'deg', 'creep',
                  'creep_reversals', 'creep_stalls', 'speed_ratio_min', 'speed_ratio_mean',
                  'speed_ratio_max', 'rise_time_s', 'overshoot_pct', 'settling_time_s',
                  'peak_time_s', 'bandwidth_3db_hz', 'double_ten_edge_hz', 'moves',
                  'max_overshoot_pct', 'max_settling_time_s', 'rms_error_rad',
                  'final_error_rad')


def run_trip(data, t0_ns=None):
    """
    Return ``'tripped: <kind> at t = <s> s'`` if a node of the run reported a trip, else None.

    The plant and controller nodes publish ``fault`` (and ``fault_time_s``, the trip's plant
    time) on ``/diagnostics``; a bag without the time gives the first diagnostic that shows the
    fault ("by t = ...", relative to the first joint state when ``t0_ns`` is given).
    """
    for stamp, _, _, values in data.diagnostics:
        kind = values.get('fault')
        if not kind or kind == 'none':
            continue
        when = values.get('fault_time_s')
        try:
            return f'tripped: {kind} at t = {float(when):.4f} s'
        except (TypeError, ValueError):
            rel = stamp - (t0_ns * 1e-9 if t0_ns is not None else 0.0)
            return f'tripped: {kind} by t = {rel:.3f} s'
    return None


def invalidate(metrics, reason):
    """Mark ``metrics`` as an invalid run: ``status`` = reason, tracking metrics None."""
    metrics['status'] = reason
    metrics['valid'] = False
    for key in _TRACKING_KEYS:
        if key in metrics:
            metrics[key] = None
    for key in ('double_ten', 'passes'):
        if key in metrics:
            metrics[key] = False


MAX_DISTORTION_PCT = 10.0
"""A sine run passes only if its output is a sine: fit residual RMS below this % of the
reference amplitude (the rule of ``core/sweep.py``: a limit cycle is not tracking)."""


def analyze_bag(path, *, topics=None, joint=None, settle_time=None, settle_periods=5.0):
    """
    Analyse one bag.

    Parameters
    ----------
    path : str or pathlib.Path
        A rosbag2 folder or an ``.mcap`` file.
    topics : dict, optional
        Role -> topic overrides (see :data:`bagdata.DEFAULT_TOPICS`).
    joint : str, optional
        Joint to analyse in multi-joint joint states.
    settle_time : float, optional
        Sines: time dropped at the start before fitting [s] (overrides ``settle_periods``).
    settle_periods : float
        Sines: periods dropped at the start before fitting when ``settle_time`` is None.

    Returns
    -------
    BagAnalysis

    Raises
    ------
    AnalysisError
        Not a bag, or no joint states in it.

    """
    data = read_bag(path, topics=topics, joint=joint)
    notes = []
    if data.truncated:
        notes.append('bag ends before its footer (recorder stopped uncleanly): read up to '
                     'the last complete record')
    if data.undecoded:
        notes.append(f'{data.undecoded} messages could not be decoded and were skipped')
    t_ns, js = _series(data)
    t_abs = t_ns * 1e-9
    theta = js.get('position', np.full(t_abs.shape, np.nan))
    omega = js.get('velocity', np.full(t_abs.shape, np.nan))
    effort = js.get('effort', np.full(t_abs.shape, np.nan))
    t0_ns = int(t_ns[0])
    # relative times from integer ns: a wall-clock epoch in float seconds has 0.2 us ulp
    t = (t_ns - t0_ns) * 1e-9
    sources = {}
    ref = data.series.get('reference')
    r = None
    if ref is not None and 'r' in ref.fields and np.any(np.isfinite(ref.fields['r'])):
        rt, rv = ref.t_ns, ref.fields['r']
        good = np.isfinite(rv)
        rt, rv = rt[good], rv[good]
        _, first = np.unique(rt, return_index=True)
        rt, rv = rt[first], rv[first]
        pos = np.clip(np.searchsorted(rt, t_ns), 0, rt.size - 1)
        if np.array_equal(rt[pos], t_ns):
            # lockstep: every joint state has the reference for its own stamp (the command
            # node publishes ahead, so there may be more references than states)
            r = rv[pos]
            sources['reference'] = f'{ref.topic} (matched to the joint states by stamp)'
        else:
            r = np.interp((t_ns - t0_ns) * 1e-9, (rt - t0_ns) * 1e-9, rv)
            sources['reference'] = f'{ref.topic} (interpolated onto the joint-state stamps)'
    exp = detect_experiment(data, t, r)
    if r is None and exp.profile in ('sine', 'ramp', 'step', 'chirp'):
        try:
            r = np.asarray(make_signal(exp.profile, exp.params).evaluate(t_abs).r, float)
            r = np.broadcast_to(r, t.shape).copy()
            sources['reference'] = 'regenerated from the stored configuration (no reference ' \
                                   'topic)'
        except (ValueError, TypeError) as exc:
            notes.append(f'reference could not be regenerated: {exc}')
    sources.update(exp.sources)
    notes.extend(exp.notes)
    metrics = {'samples': int(t.size), 'duration_s': float(t[-1]) if t.size else 0.0,
               'rate_hz': float(1.0 / np.median(np.diff(t))) if t.size > 1 else None,
               'truncated': bool(data.truncated), 'status': 'ok', 'valid': True}
    hyd = exp.plant.hydraulics
    p_load = effort / hyd.displacement
    series = {'t': t, 'theta': theta, 'omega': omega, 'effort': effort, 'p_load': p_load}
    if np.any(np.isfinite(p_load)):
        metrics['peak_load_pressure_mpa'] = float(np.nanmax(np.abs(p_load)) * 1e-6)
        metrics['peak_load_pressure_fraction_ps'] = float(np.nanmax(np.abs(p_load))
                                                          / hyd.supply_pressure)
    cmd = data.series.get('valve_command')
    if cmd is not None:
        u = cmd.fields.get('data', np.array([]))
        series['t_u'], series['u'] = (cmd.t_ns - t0_ns) * 1e-9, u
        if u.size:
            metrics['peak_command_v'] = float(np.nanmax(np.abs(u)))
            metrics['command_saturation_pct'] = float(
                100.0 * np.mean(np.abs(u) >= 0.999 * hyd.command_limit))
    if r is not None:
        err = r - theta
        series['r'], series['error'] = r, err
        metrics['max_abs_error_rad'] = float(np.nanmax(np.abs(err)))
        metrics['max_abs_error_deg'] = float(np.nanmax(np.abs(err)) * RAD_TO_DEG)
        try:
            _profile_metrics(exp, t, r, theta, omega, series, metrics, notes,
                             {'settle_time': settle_time, 'settle_periods': settle_periods})
        except ValueError as exc:
            notes.append(f'{exp.profile} metrics not computed: {exc}')
    else:
        notes.append('no reference (topic missing and none could be regenerated): tracking '
                     'metrics not computed')
    trip = run_trip(data, t0_ns)
    if trip is None and exp.profile == 'sine' and metrics.get('amplitude_error_pct') is not None \
            and metrics['amplitude_error_pct'] < -100.0 + OUTPUT_STOPPED_PCT:
        trip = 'invalid: output stopped (amplitude under ' \
            f'{OUTPUT_STOPPED_PCT:g} % of the reference)'
    if trip is not None:
        invalidate(metrics, trip)
        notes.append(f'{trip}: tracking metrics left empty')
    fr = data.series.get('friction')
    if fr is not None and 'data' in fr.fields:
        series['friction_speed'] = np.interp((fr.t_ns - t0_ns) * 1e-9, t, omega)
        series['friction_torque'] = fr.fields['data']
        sources['friction'] = f'{fr.topic} (true friction published by the plant)'
    elif np.any(np.isfinite(effort)) and np.any(np.isfinite(omega)) and t.size > 2:
        accel_max = None
        if exp.profile == 'ramp':
            # ramps: keep the steady-speed part only (acceleration transients dropped)
            accel_max = 10.0 * abs(float(exp.params.get('rate', 0.0)) or 1e-6)
        speed, tf = friction_estimate(t, omega, effort, exp.plant,
                                      load=_load_torque(exp.plant, t_abs), accel_max=accel_max)
        series['friction_speed'], series['friction_torque'] = speed, tf
        sources['friction'] = 'torque balance D_m p_L - J alpha - B omega - T_L'
    if 'friction_torque' in series and series['friction_torque'].size:
        model = friction_torque(series['friction_speed'], exp.plant.friction)
        dev = series['friction_torque'] - model
        metrics['friction_vs_model_rmse_nm'] = float(np.sqrt(np.mean(dev ** 2)))
    name = data.name
    if name == 'bag':
        # `ehservo run` writes OUT/bag: the run folder names the experiment
        name = Path(path).resolve().parent.name or name
    return BagAnalysis(bag=str(path), name=name, controller=exp.controller,
                       profile=exp.profile, params=dict(exp.params), sources=sources,
                       metrics=metrics, notes=notes, series=series, experiment=exp)


_ENVELOPES = {}


def _envelope(plant, amplitude):
    """Return the plant's sine envelope at ``amplitude`` [rad] (reference-plant.md sec. 3)."""
    if not (amplitude > 0.0 and math.isfinite(amplitude)):
        return None
    key = (plant, round(amplitude, 12))
    if key not in _ENVELOPES:
        _ENVELOPES[key] = float(frequency_limit(plant, amplitude))
    return _ENVELOPES[key]


def _setpoint_metrics(t, r, theta, p):
    """
    Return the metrics of a setpoint run: each move as a step to its target, and the run.

    A move is measured from its start to the next one's (or the end): rise 10-90 %,
    overshoot and 2 % settling of the angle relative to the angle at the move's start
    (``core.metrics.step_metrics``; a move that does not settle in its window has
    ``settling_time_s`` None, and so has the run's worst). A target equal to the angle at
    the move's start has no step metrics.
    """
    starts = list(p['times']) + [math.inf]
    moves = []
    for i, target in enumerate(p['targets']):
        win = (t >= starts[i] - 1e-12) & (t < starts[i + 1] - 1e-12)
        before = np.flatnonzero(t < starts[i] - 1e-12)
        y0 = float(theta[before[-1]]) if before.size else float(theta[0])
        move = {'target_rad': float(target), 'time_s': float(starts[i]),
                'travel_rad': float(target) - y0, 'rise_time_s': None, 'overshoot_pct': None,
                'settling_time_s': None}
        if np.count_nonzero(win) >= 2 and target != y0:
            sm = step_metrics(t[win], float(target), theta[win], initial=y0,
                              step_time=starts[i])
            move.update(rise_time_s=_finite(sm.rise_time), overshoot_pct=_finite(
                sm.overshoot_pct), settling_time_s=_finite(sm.settling_time))
        moves.append(move)
    over = [m['overshoot_pct'] for m in moves if m['overshoot_pct'] is not None]
    settle = [m['settling_time_s'] for m in moves]
    err = r - theta
    return {'moves': moves, 'targets_rad': [float(v) for v in p['targets']],
            'move_times_s': [float(v) for v in p['times']],
            'max_overshoot_pct': max(over) if over else None,
            'max_settling_time_s': max(settle) if settle and None not in settle else None,
            'rms_error_rad': float(np.sqrt(np.nanmean(err ** 2))),
            'final_error_rad': float(err[-1])}


def _finite(value):
    return float(value) if value is not None and math.isfinite(value) else None


def _profile_metrics(exp, t, r, theta, omega, series, metrics, notes, settle):
    p = exp.params
    if exp.profile == 'sine':
        f = float(p['frequency'])
        tr = tracking_error_at(t, r, theta, f, **settle)
        amp = float(tr.ref_fit.amplitude)
        dt_ok = bool(double_ten(tr.amplitude_error_pct, tr.phase_error_deg))
        dist = float(100.0 * tr.out_fit.residual_rms / max(amp, 1e-300))
        metrics.update(frequency_hz=f, amplitude_deg=amp * RAD_TO_DEG,
                       amplitude_error_pct=float(tr.amplitude_error_pct),
                       phase_error_deg=float(tr.phase_error_deg), double_ten=dt_ok,
                       distortion_pct=dist, passes=dt_ok and dist < MAX_DISTORTION_PCT,
                       fit_periods=int(tr.ref_fit.periods),
                       fit_window_s=[float(tr.ref_fit.t_start), float(tr.ref_fit.t_end)],
                       envelope_hz=_envelope(exp.plant, amp))
        if 'u' in series and len(series['u']):
            win = (series['t_u'] >= tr.ref_fit.t_start - 1e-9) \
                & (series['t_u'] <= tr.ref_fit.t_end + 1e-9)
            if np.any(win):
                u_max = exp.plant.hydraulics.command_limit
                metrics['saturated_pct'] = float(100.0 * np.mean(
                    np.abs(series['u'][win]) >= u_max * (1.0 - 1e-9)))
    elif exp.profile == 'ramp':
        rm = ramp_metrics(t, r, theta, unit='rad')
        deg = rm.to_unit('deg')
        metrics.update(rate_rad_s=float(p.get('rate', math.nan)),
                       rate_deg_s=float(p.get('rate', math.nan)) * RAD_TO_DEG,
                       mse=rm.mse, mae=rm.mae, rmse=rm.rmse, mape=rm.mape, unit=rm.unit,
                       max_abs_error=rm.max_abs_error, mape_min_ref=rm.mape_min_ref,
                       deg={'mse': deg.mse, 'mae': deg.mae, 'rmse': deg.rmse,
                            'mape': deg.mape, 'unit': deg.unit,
                            'max_abs_error': deg.max_abs_error})
        rate = float(p.get('rate', 0.0))
        if rate != 0.0 and np.all(np.isfinite(omega)):
            cm = creep_metrics(t, omega, expected_speed=rate)
            metrics.update(creep=cm.creep, creep_reversals=cm.reversals,
                           creep_stalls=cm.stalls, speed_ratio_min=cm.min_ratio,
                           speed_ratio_mean=cm.mean_ratio, speed_ratio_max=cm.max_ratio)
        elif rate != 0.0:
            notes.append('no speed channel: creep not assessed')
    elif exp.profile == 'step':
        ts = float(p.get('time', 0.0))
        after = t >= ts - 1e-12
        before = np.flatnonzero(t < ts - 1e-12)
        y0 = float(theta[before[-1]]) if before.size else float(theta[0])
        sm = step_metrics(t[after], float(r[-1]), theta[after], initial=y0, step_time=ts)
        metrics.update(step_rad=float(r[-1] - y0), step_time_s=ts, rise_time_s=sm.rise_time,
                       overshoot_pct=sm.overshoot_pct, settling_time_s=sm.settling_time,
                       peak_time_s=sm.peak_time)
    elif exp.profile == SETPOINT and 'targets' in p:
        metrics.update(_setpoint_metrics(t, r, theta, p))
    elif exp.profile == 'chirp':
        f0, f1 = float(p.get('f0', 0.0)), float(p.get('f1', 0.0))
        lo, hi = min(f0, f1), max(f0, f1)
        if not _uniform(t):
            notes.append('joint states not uniformly sampled: Bode estimate on resampled data')
            tu = np.linspace(t[0], t[-1], t.size)
            r, theta, t = np.interp(tu, t, r), np.interp(tu, t, theta), tu
        bode = bode_estimate(t, r, theta, f_min=max(lo, 1e-9), f_max=hi)
        bw3, edge = _bode_edges(bode)
        low = int(np.count_nonzero(np.asarray(bode['coherence']) < MIN_COHERENCE))
        if low:
            notes.append(f'{low} of {len(bode["coherence"])} Bode points have coherence < '
                         f'{MIN_COHERENCE:g} and do not set the bandwidth edges')
        metrics.update(f0_hz=f0, f1_hz=f1, amplitude_deg=float(p.get('amplitude', math.nan))
                       * RAD_TO_DEG, bandwidth_3db_hz=bw3, double_ten_edge_hz=edge,
                       envelope_hz=_envelope(exp.plant, float(p.get('amplitude', 0.0))),
                       bode=bode)


def analyze_bags(paths, **kw):
    """Analyse every bag of ``paths`` (see :func:`analyze_bag`); return a list of BagAnalysis."""
    return [analyze_bag(p, **kw) for p in paths]
