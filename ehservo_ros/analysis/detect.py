"""
Detect the experiment of a bag: profile and its parameters, controller kind, plant.

First from the configuration the recorder stored in the bag (rosbag2 ``custom_data``, MCAP
metadata records, attachments: any YAML or JSON text holding a ``profile`` and a controller
``kind``), else from the topics: the reference signal is classified as constant, step, ramp
(linear fit), sine (FFT peak refined by a least-squares sine fit; a faded-in sine by a fit of
the command node's fade-in envelope), chirp (instantaneous frequency from zero crossings,
linear or log), multisine (FFT peaks) or speed stairs (speed plateaus), the last three refined
by least squares on the core's own signal; the controller kind is looked for in the
diagnostics and in the bag's name. Every result says where it came from.
"""

from dataclasses import dataclass, field, fields
import math
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from .bagdata import metadata_texts, parse_text
from ..core.experiment import SETPOINT
from ..core.metrics import sine_fit
from ..core.paramspec import from_mapping, ParameterError
from ..core.plant_params import PlantParams
from ..core.signals import _smooth, make_signal, ShapedSetpoints, ShaperParams, SIGNALS

__all__ = [
    'CONTROLLER_KINDS',
    'Experiment',
    'detect_experiment',
    'classify_reference',
    'setpoint_moves',
    'SETPOINT_TOLERANCE',
]

CONTROLLER_KINDS = ('pid_ff', 'pid_tuned', 'pid', 'smc_paper', 'smc_plus')

#: a setpoint reference is accepted when the core shaper regenerates it within this fraction
#: of its travel (largest absolute difference); lockstep bags match to rounding (~1e-15)
SETPOINT_TOLERANCE = 1e-6

# the limits of the setpoint shaper (core.signals.ShaperParams), as the command node names them
_LIMITS = ('max_speed', 'max_accel', 'max_jerk')

_NOT_PARAMS = {'profile', 'controller', 'kind', 'mode', 'duration', 'rate', 'name',
               'controller_kind', 'params', 'parameters'}


@dataclass
class Experiment:
    """
    What was run, and how each part was found out.

    Attributes
    ----------
    profile : str
        A :data:`core.signals.SIGNALS` name, or ``'unknown'``.
    params : dict
        The profile's parameters (rad, Hz, s); from the topics, times are relative to the
        first joint state.
    controller : str
        Controller kind, or ``'unknown'``.
    plant : PlantParams
        Plant parameters (stored configuration, else the reference plant's defaults).
    sources : dict
        ``profile``, ``controller``, ``plant`` -> where the value came from.
    notes : list of str
        Anything the reader should know (e.g. a configuration that could not be parsed).

    """

    profile: str = 'unknown'
    params: dict = field(default_factory=dict)
    controller: str = 'unknown'
    plant: PlantParams = field(default_factory=PlantParams)
    sources: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)


def _mappings(data):
    """Yield ``(source, mapping)`` for every configuration mapping stored in the bag."""
    texts = list(metadata_texts(data))
    rosbag2 = data.metadata.get('rosbag2', {}).get('serialized_metadata')
    if rosbag2 and 'rosbag2.custom_data' not in data.metadata:
        info = parse_text(rosbag2)
        if isinstance(info, dict):
            for key, value in (info.get('custom_data') or {}).items():
                texts.append((f'custom_data {key}', str(value)))
    for name, mapping in data.metadata.items():
        if name not in ('rosbag2', 'rosbag2.custom_data'):
            yield f'metadata {name}', mapping
    for source, text in texts:
        if source.startswith('metadata rosbag2.serialized'):
            continue
        obj = parse_text(text)
        if isinstance(obj, dict):
            yield source, obj


def _walk(obj, path=()):
    """Yield ``(path, mapping)`` for every mapping inside ``obj``."""
    if isinstance(obj, dict):
        yield path, obj
        for key, value in obj.items():
            yield from _walk(value, path + (str(key),))
    elif isinstance(obj, list):
        for i, value in enumerate(obj):
            yield from _walk(value, path + (str(i),))


def _unflatten(mapping):
    out = {}
    for key, value in mapping.items():
        parts = str(key).split('.')
        node = out
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                break
        else:
            node[parts[-1]] = value
    return out


def _profile_params(mapping, profile):
    """Return the parameters of ``profile`` found beside a ``profile`` key."""
    flat = _unflatten(mapping)
    for key in (profile, 'params', 'parameters', 'signal'):
        value = flat.get(key)
        if isinstance(value, dict):
            return {k: v for k, v in value.items() if isinstance(v, (int, float, str))
                    and not isinstance(v, bool)}
    return {k: v for k, v in flat.items() if k not in _NOT_PARAMS
            and isinstance(v, (int, float)) and not isinstance(v, bool)}


def _controller_in(path, mapping):
    """Return a controller kind named by ``mapping`` (None if it names none)."""
    for key in ('controller', 'controller_kind', 'kind'):
        value = mapping.get(key)
        if isinstance(value, dict):
            value = value.get('kind') or value.get('type')
        if isinstance(value, str) and value:
            if key == 'kind' and not any('controller' in p for p in path) \
                    and value not in CONTROLLER_KINDS:
                continue
            return value
    return None


def _node_parameters(roots, node):
    """
    Merge the ``ros__parameters`` of ``node`` over every stored file, in stored order.

    As ROS loads several ``--params-file`` arguments: a later file overrides an earlier one.
    """
    merged, sources = {}, []
    for source, root in roots:
        group = root.get(node) if isinstance(root, dict) else None
        if not isinstance(group, dict):
            continue
        params = group.get('ros__parameters', group)
        if isinstance(params, dict):
            _deep_update(merged, _unflatten(params))
            sources.append(source)
    return merged, sources


def _deep_update(dst, src):
    for key, value in src.items():
        if isinstance(value, dict) and isinstance(dst.get(key), dict):
            _deep_update(dst[key], value)
        else:
            dst[key] = value


def _set_profile(exp, profile, params, source):
    """Record a stored profile if the core's signal factory accepts it (defaults filled in)."""
    try:
        sig = make_signal(profile, params)
    except ParameterError as exc:
        exp.notes.append(f'stored profile {profile!r} ({source}) refused: {exc}')
        return False
    exp.profile = profile
    exp.params = {f.name: getattr(sig, f.name) for f in fields(sig)}
    exp.sources['profile'] = f'configuration ({source})'
    return True


def _set_setpoint(exp, values, step, source):
    """
    Record a stored ``profile: setpoint``: the shaper's limits, period and initial angle.

    ``values`` are the command node's ``setpoint.*`` parameters (missing ones: the node's
    defaults), ``step`` its period. The targets are on no configuration (they come on
    ``/setpoint``): :func:`detect_experiment` recovers them from the reference with these
    limits.
    """
    values = values if isinstance(values, dict) else {}
    try:
        limits = from_mapping(ShaperParams, {**{k: v for k, v in values.items()
                                                if k in _LIMITS}, 'dt': step},
                              prefix='setpoint.')
        initial = float(values.get('initial', 0.0))
    except (ParameterError, TypeError, ValueError) as exc:
        exp.notes.append(f'stored setpoint limits ({source}) refused: {exc}')
        return
    exp.profile = SETPOINT
    exp.params = {'max_speed': limits.max_speed, 'max_accel': limits.max_accel,
                  'max_jerk': limits.max_jerk, 'dt': limits.dt, 'initial': initial}
    exp.sources['profile'] = f'configuration ({source})'


def _experiment_file(roots):
    """Return ``(source, mapping)`` of the first stored ``ehservo run`` experiment file."""
    for source, root in roots:
        if isinstance(root, dict) and isinstance(root.get('experiment'), dict):
            return source, root['experiment']
    return None, None


def _from_config(data, exp):
    """
    Fill ``exp`` from the stored configuration, as ``ehservo run`` configured the nodes.

    The ``command_node``/``controller_node``/``plant_node`` groups of the stored parameter
    files are merged in stored order (a later file overrides an earlier one, as ROS does with
    several ``--params-file``); an ``ehservo run`` experiment file, when stored, is applied
    on top (its ``profile``, ``signal``, ``controller`` and ``overrides`` are what the runner
    passes to the nodes after their base files). Failing both, any mapping with a
    ``profile`` key (or a ``controller``) is used.
    """
    roots = list(_mappings(data))
    e_src, experiment = _experiment_file(roots)
    overrides = (experiment or {}).get('overrides') or {}
    groups = {}
    for node in ('command_node', 'controller_node', 'plant_node'):
        params, srcs = _node_parameters(roots, node)
        extra = overrides.get(node)
        if isinstance(extra, dict) and extra:
            _deep_update(params, _unflatten(extra))
            srcs = srcs + [f'{e_src} overrides']
        groups[node] = (params, srcs)
    command, c_src = groups['command_node']
    profile = command.get('profile')
    if experiment and isinstance(experiment.get('profile'), str):
        profile = experiment['profile']
        c_src = c_src + [e_src]
    if profile == SETPOINT:
        node = command.get('node') if isinstance(command.get('node'), dict) else {}
        _set_setpoint(exp, command.get(SETPOINT),
                      (experiment or {}).get('step', node.get('step', ShaperParams().dt)),
                      'stored ' + ', '.join(c_src))
    elif isinstance(profile, str) and profile in SIGNALS:
        params = _profile_params(command, profile) if profile == command.get('profile') \
            else {}
        if experiment and isinstance(experiment.get('signal'), dict) \
                and experiment.get('profile') == profile:
            params.update(experiment['signal'])
        _set_profile(exp, profile, params, 'stored ' + ', '.join(c_src))
    controller, k_src = groups['controller_node']
    kind = controller.get('kind') or controller.get('controller')
    if experiment and isinstance(experiment.get('controller'), str):
        kind, k_src = experiment['controller'], k_src + [e_src]
    if isinstance(kind, str) and kind:
        exp.controller = kind
        exp.sources['controller'] = 'configuration (stored ' + ', '.join(k_src) + ')'
    plant, p_src = groups['plant_node']
    if p_src:
        try:
            exp.plant = from_mapping(PlantParams, plant, strict=False)
            exp.sources['plant'] = 'configuration (stored ' + ', '.join(p_src) + ')'
        except ParameterError as exc:
            exp.notes.append(f'stored plant configuration refused: {exc}; using the '
                             'reference plant')
    for source, root in roots:
        for path, mapping in _walk(root):
            if 'ros__parameters' in path:
                continue
            profile = mapping.get('profile')
            if 'profile' not in exp.sources and profile == SETPOINT:
                values = _profile_params(mapping, profile)
                _set_setpoint(exp, values, mapping.get('step', values.get('dt', 1e-3)),
                              source)
            elif 'profile' not in exp.sources and isinstance(profile, str) \
                    and profile in SIGNALS:
                _set_profile(exp, profile, _profile_params(mapping, profile), source)
            if 'controller' not in exp.sources:
                kind = _controller_in(path, mapping)
                if kind:
                    exp.controller = kind
                    exp.sources['controller'] = f'configuration ({source})'


def _zero_crossing_freq(t, x):
    """Return (times, instantaneous frequency [Hz]) from the zero crossings of ``x``."""
    s = np.signbit(x)
    idx = np.flatnonzero(s[1:] != s[:-1])
    if idx.size < 4:
        return np.array([]), np.array([])
    x0, x1 = x[idx], x[idx + 1]
    tc = t[idx] + (t[idx + 1] - t[idx]) * x0 / (x0 - x1)
    half = np.diff(tc)
    return 0.5 * (tc[1:] + tc[:-1]), 0.5 / half


def _refine_frequency(t, r, fp):
    """Return ``(f, fit)``: the sine frequency near ``fp`` [Hz] with the least residual."""
    best = None
    df = 1.0 / (t[-1] - t[0])
    for f in np.linspace(max(fp - df, 0.5 * fp), fp + df, 81):
        try:
            fit = sine_fit(t, r, float(f))
        except ValueError:
            continue
        if best is None or fit.residual_rms < best[1].residual_rms:
            best = (float(f), fit)
    if best is None:
        return None, None
    f, fit = best
    lo, hi = f - 2.0 * df / 80.0, f + 2.0 * df / 80.0
    for _ in range(30):
        m1, m2 = lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0
        if sine_fit(t, r, m1).residual_rms < sine_fit(t, r, m2).residual_rms:
            hi = m2
        else:
            lo = m1
    f = 0.5 * (lo + hi)
    return f, sine_fit(t, r, f)


def _faded_fit(t, r, f, periods):
    """
    Fit ``offset + e(t) (a sin + b cos)(2 pi f t)`` with the fade-in envelope of core Sine.

    ``e`` is the C3 smooth step over ``periods / f`` seconds from t = 0 (``signals.Sine``
    with ``fade_in``); linear least squares in ``(a, b, offset)``. Returns ``(residual rms,
    amplitude, phase, offset)``.
    """
    w = 2.0 * math.pi * f
    env = _smooth(t * f / periods)[0]
    design = np.column_stack([env * np.sin(w * t), env * np.cos(w * t), np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(design, r, rcond=None)
    resid = r - design @ coef
    a, b, c = (float(v) for v in coef)
    return float(np.sqrt(np.mean(resid ** 2))), math.hypot(a, b), math.atan2(b, a), c


def _faded_sine(t, r, fp):
    """
    Return the parameters of a faded-in sine (``Sine`` with ``fade_in`` > 0), or None.

    The frequency comes from the last half (past any fade-in), the fade length in periods
    from a grid of quarter periods refined by a golden-section search on the residual.
    """
    tail = t >= t[0] + 0.5 * (t[-1] - t[0])
    if np.count_nonzero(tail) < 8 or fp * (t[-1] - t[0]) < 4.0:
        return None
    f, tail_fit = _refine_frequency(t[tail], r[tail], fp)
    if f is None or tail_fit.residual_rms >= 0.02 * tail_fit.amplitude:
        return None
    top = 0.9 * f * (t[-1] - t[0])
    grid = np.arange(0.25, top, 0.25)
    if grid.size == 0:
        return None
    res = [_faded_fit(t, r, f, n)[0] for n in grid]
    k = int(np.argmin(res))
    n = _golden(lambda x: _faded_fit(t, r, f, x)[0], grid[max(k - 1, 0)],
                grid[min(k + 1, grid.size - 1)])
    # the tail fixes the frequency to ~1e-8: refine it on the whole record, then the fade
    df = 1.0 / (t[-1] - t[0])
    f = _golden(lambda x: _faded_fit(t, r, x, n)[0], f - 1e-3 * df, f + 1e-3 * df)
    n = _golden(lambda x: _faded_fit(t, r, f, x)[0], n - 0.01, n + 0.01)
    rms, amp, phase, offset = _faded_fit(t, r, f, n)
    if not rms < 0.02 * amp:
        return None
    return {'amplitude': amp, 'frequency': float(f), 'offset': offset, 'phase': phase,
            'fade_in': float(n)}


def _golden(cost, lo, hi, iters=60):
    """Return the minimiser of a unimodal ``cost`` on ``[lo, hi]`` (golden section)."""
    golden = (math.sqrt(5.0) - 1.0) / 2.0
    for _ in range(iters):
        m1, m2 = hi - golden * (hi - lo), lo + golden * (hi - lo)
        if cost(m1) < cost(m2):
            hi = m2
        else:
            lo = m1
    return 0.5 * (lo + hi)


def _refit(profile, fixed, names, x0, t, r, lower=None):
    """
    Refine the parameters ``names`` of ``profile`` so that the core's signal reproduces ``r``.

    Least squares on ``make_signal(profile, fixed + names).evaluate(t).r - r`` from ``x0``;
    returns ``(params, residual rms)`` or ``(None, inf)`` when the core refuses the values.
    """
    def build(x):
        values = dict(fixed)
        for name, v in zip(names, x):
            if isinstance(values.get(name), tuple):
                values[name] = tuple(float(u) for u in v)
            else:
                values[name] = float(v)
        return values

    sizes = [len(v) if isinstance(v, (list, tuple)) else 1 for v in x0]
    flat = np.concatenate([np.atleast_1d(np.asarray(v, dtype=float)) for v in x0])

    def unflat(x):
        out, i = [], 0
        for n, v0 in zip(sizes, x0):
            out.append(tuple(x[i:i + n]) if isinstance(v0, (list, tuple)) else x[i])
            i += n
        return out

    def resid(x):
        try:
            return make_signal(profile, build(unflat(x))).evaluate(t).r - r
        except ParameterError:
            return np.full(r.shape, 1e3 * (float(np.ptp(r)) + 1.0))

    lb = -np.inf if lower is None else np.concatenate(
        [np.full(n, b) for n, b in zip(sizes, lower)])
    try:
        sol = least_squares(resid, flat, bounds=(lb, np.inf), x_scale='jac', xtol=1e-14,
                            ftol=1e-14, gtol=1e-14, max_nfev=400)
    except ValueError:
        return None, math.inf
    params = build(unflat(sol.x))
    return params, float(np.sqrt(np.mean(resid(sol.x) ** 2)))


def _multisine(t, r, spec, freqs):
    """Return the parameters of a sum of sines (``Multisine``) or None."""
    peaks = [i for i in range(1, spec.size - 1)
             if spec[i] > spec[i - 1] and spec[i] >= spec[i + 1] and spec[i] > 0.05 * spec.max()]
    peaks = sorted(peaks, key=lambda i: -spec[i])[:8]
    if len(peaks) < 2:
        return None
    fs = sorted(float(freqs[i]) for i in peaks)
    w = 2.0 * math.pi * np.array(fs)
    design = np.column_stack([np.sin(np.outer(t, w)), np.cos(np.outer(t, w)), np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(design, r, rcond=None)
    n = len(fs)
    a, b = coef[:n], coef[n:2 * n]
    params, rms = _refit('multisine', {'amplitudes': (), 'frequencies': (), 'phases': ()},
                         ('amplitudes', 'frequencies', 'phases', 'offset'),
                         (tuple(np.hypot(a, b)), tuple(fs), tuple(np.arctan2(b, a)),
                          float(coef[-1])), t, r)
    if params is None or not rms < 0.02 * max(params['amplitudes']):
        return None
    return params


def _log_chirp(t, r, tc, fi, span):
    """Return the parameters of a logarithmic chirp or None (zero-crossing frequencies)."""
    if fi.size < 8 or np.any(fi <= 0.0):
        return None
    coef = np.polyfit(tc - t[0], np.log(fi), 1)
    rel = np.sqrt(np.mean((np.log(fi) - np.polyval(coef, tc - t[0])) ** 2))
    if rel > 0.05:
        return None
    duration = float(t[-1] - t[0])
    f0 = float(np.exp(np.polyval(coef, 0.0)))
    f1 = float(np.exp(np.polyval(coef, duration)))
    params, rms = _refit('chirp', {'method': 'log', 'duration': duration},
                         ('amplitude', 'f0', 'f1', 'offset', 'phase'),
                         (0.5 * span, f0, f1, float(np.mean(r)), 0.0), t, r)
    if params is None or not rms < 0.02 * params['amplitude']:
        return None
    return params


def _speed_stairs(t, r, span):
    """
    Return the parameters of constant-speed stairs (``SpeedStairs``) or None.

    Plateaus of the numerical speed give the stairs' speeds and a first guess of the
    timing; least squares on the core's signal settles start, dwell and transition.
    """
    v = np.gradient(r, t)
    vspan = float(np.ptp(v))
    if vspan <= 0.0:
        return None
    flat = np.abs(np.gradient(v, t)) * (t[-1] - t[0]) < 1e-3 * vspan
    edges = np.flatnonzero(np.diff(flat.astype(int)))
    bounds = np.concatenate([[0], edges + 1, [t.size]])
    runs = [(a, b) for a, b in zip(bounds[:-1], bounds[1:]) if flat[a] and b - a > 2]
    stairs = [(a, b) for a, b in runs if abs(float(np.median(v[a:b]))) > 1e-3 * vspan]
    if not stairs:
        return None
    speeds = tuple(float(np.median(v[a:b])) for a, b in stairs)
    dwell = float(np.median([t[b - 1] - t[a] for a, b in stairs]))
    a0 = stairs[0][0]
    moving = np.flatnonzero(np.abs(v) > 1e-3 * vspan)
    start = float(t[moving[0]]) if moving.size else float(t[0])
    transition = max(float(t[a0] - start), 2.0 * float(np.median(np.diff(t))))
    ends = not (stairs[-1][1] >= t.size - 2)
    params, rms = _refit('speed_stairs', {'speeds': speeds, 'end_at_rest': ends},
                         ('speeds', 'dwell', 'transition', 'start', 'offset'),
                         (speeds, dwell, transition, start, float(r[0])), t, r)
    if params is None or not rms < 1e-3 * span:
        return None
    return params


def _rest_runs(r):
    """
    Return ``[(a, b)]``: index ranges (b exclusive, at least 2 samples) where ``r`` repeats.

    The shaper at rest returns its position unchanged and lands exactly on the target, so a
    rest is a run of equal samples (to 4 ulp: a bag keeps the float64 it was given).
    """
    tol = 4.0 * float(np.spacing(np.max(np.abs(r))))
    same = np.concatenate([[0], (np.abs(np.diff(r)) <= tol).astype(np.int8), [0]])
    edges = np.flatnonzero(np.diff(same))
    return [(int(a), int(b) + 1) for a, b in zip(edges[::2], edges[1::2])]


def _shaped(targets, times, n, limits, initial):
    """Return the first ``n`` samples of the core shaper's reference (``ShapedSetpoints``)."""
    sig = ShapedSetpoints(targets, times, (n - 1) * limits.dt, params=limits, initial=initial)
    return sig.evaluate(np.arange(n) * limits.dt).r


def _last_target(seg, limits, initial, tol):
    """
    Return ``(target, seen)`` of a move still under way at the end of the record.

    The shaper brakes later for a farther target, so the first sample where its reference
    leaves ``seg`` says whether a trial target is too near (below ``seg`` for an upward move)
    or too far: bisection. ``seen`` is False when the record ends before any braking, and
    then ``target`` is only the nearest value consistent with it.
    """
    up = seg[-1] >= initial
    sign = 1.0 if up else -1.0
    near = float(np.max(seg) if up else np.min(seg))
    travel = abs(near - initial) + limits.max_speed ** 2 / limits.max_accel \
        + limits.max_speed * limits.max_accel / limits.max_jerk

    def side(target):
        dev = sign * (_shaped([target], [0.0], seg.size, limits, initial) - seg)
        bad = np.flatnonzero(np.abs(dev) > tol)
        return 0.0 if bad.size == 0 else float(np.sign(dev[bad[0]]))

    far = near + sign * 2.0 * travel
    for _ in range(20):
        if side(far) >= 0.0:
            break
        far += sign * 2.0 * travel
    else:
        return far, False
    lo, hi = near, far
    if side(lo) >= 0.0:
        return lo, side(lo) == 0.0 and side(lo + sign * travel) != 0.0
    for _ in range(45):
        mid = 0.5 * (lo + hi)
        if side(mid) < 0.0:
            lo = mid
        else:
            hi = mid
    # braking was seen if a farther target no longer fits
    return hi, side(hi + sign * max(1e-6 * travel, 1e3 * tol)) != 0.0


def _shortest_decimal(value, rel):
    """Return the decimal with the fewest significant digits within ``rel`` of ``value``."""
    for digits in range(1, 17):
        x = float(f'{value:.{digits - 1}e}')
        if abs(x - value) <= rel * abs(value):
            return x
    return value


def _limit_candidates(peak, reached, default, rel):
    """
    Return trial values of one shaper limit, the preferred first.

    A reached limit is known to ``rel`` of its value; a configured limit is a short decimal
    (YAML), so the shortest decimal within ``rel`` comes first: the shaper's discrete
    decisions (bisection, landing) make a 1e-10 error in a limit visible in its reference.
    """
    if reached:
        return list(dict.fromkeys([_shortest_decimal(peak, rel), peak]))
    # never reached: any value above the peak that does not bind fits; the shipped one first
    return ([default] if default >= peak else []) + [1.5 * peak]


def setpoint_moves(t, r, *, limits=None, initial=None):
    """
    Recover a ``profile: setpoint`` reference: shaped moves between constant targets.

    The reference must be sampled once per shaper step (the command node steps its
    :class:`~ehservo_ros.core.signals.SetpointShaper` once per published reference; a lockstep
    bag matches it to the joint states by stamp). Rests are runs of equal samples; a move
    starts at the first sample that leaves a rest (the target was set at or before it) and
    its target is the next rest (a move still under way at the end: the target by
    bisection on the shaper). The limits come from the samples: jerk from the first step of
    a move from rest (``6 |r_1 - r_0| / dt^3``), acceleration and speed from plateaus of the
    second and first differences; a limit no move reaches is not identifiable, so the
    shipped one (``ShaperParams``) is tried first, else 1.5 times the peak. The core's
    :class:`~ehservo_ros.core.signals.ShapedSetpoints` must then regenerate ``r`` within
    :data:`SETPOINT_TOLERANCE` of the travel.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times [s] from the first reference (uniform).
    r : numpy.ndarray
        Reference angle [rad].
    limits : ShaperParams, optional
        Known limits and period (a stored configuration); estimated when None.
    initial : float, optional
        Angle the shaper started from; reconstructed when None.

    Returns
    -------
    dict or None
        ``targets``, ``times`` (the step at which each move starts), ``initial``,
        ``max_speed``, ``max_accel``, ``max_jerk``, ``dt``, ``reached`` (which limits a move
        reached), ``last_target_seen`` (False: the record ends before the last move
        brakes, and its target is only the nearest one consistent with it) and ``residual``
        (largest difference / travel); None when ``r`` is not such a reference.

    """
    t = np.asarray(t, dtype=float)
    r = np.asarray(r, dtype=float)
    n = r.size
    if n < 8:
        return None
    # the period in whole ns (bag stamps are integer ns): the shaper's decisions are
    # discrete, a period off by 1e-15 moves a landing by one step
    dt = round(float(np.median(np.diff(t))) * 1e9) / 1e9
    if not dt > 0.0 or np.max(np.abs(np.diff(t) - dt)) > 1e-3 * dt or abs(t[0]) > 1e-3 * dt:
        return None
    if limits is not None:
        dt = limits.dt
    travel = float(np.ptp(r))
    rests = _rest_runs(r)
    if not rests or travel <= 0.0:
        return None
    # moves: (first index, value at rest before it or None, landing index or None)
    moves = []
    if rests[0][0] > 0:
        moves.append((0, None, rests[0][0]))
    for (a, b), nxt in zip(rests, rests[1:] + [None]):
        if b < n:
            moves.append((b, float(r[b - 1]), None if nxt is None else nxt[0]))
    if not moves:
        return None
    if moves[0][1] is None:
        if initial is None:
            if moves[0][2] is not None and moves[0][2] < 2:
                return None
            # the first two steps from rest at full jerk: r_k = r_init + J (k dt)^3 / 6 (k = 1, 2)
            initial = float(r[0] - (r[1] - r[0]) / 7.0)
        moves[0] = (0, float(initial), moves[0][2])
    elif initial is None:
        initial = float(r[0])
    for s, p0, land in moves:
        # from rest the shaper starts at full jerk: r_k - r_rest = J (k dt)^3 / 6, k = 1, 2
        # (cheap: a ramp gives 2, a smooth step 16 or more)
        if (n if land is None else land) - s > 2 and \
                not abs((r[s + 1] - p0) - 8.0 * (r[s] - p0)) <= 1e-6 * abs(r[s + 1] - p0):
            return None
    first_steps = [abs(float(r[s]) - p0) for s, p0, _ in moves]
    d1 = np.abs(np.diff(r))
    d2 = np.abs(np.diff(r, 2))
    defaults = ShaperParams()
    peaks, reached = {}, {}
    for name, values, scale in (('max_speed', d1, dt), ('max_accel', d2, dt ** 2)):
        top = float(values.max())
        near = values >= top * (1.0 - 1e-6)
        reached[name] = int(np.count_nonzero(near)) >= 3
        peaks[name] = float(np.mean(values[near]) if reached[name] else top) / scale
    peaks['max_jerk'] = 6.0 * max(first_steps) / dt ** 3
    reached['max_jerk'] = True
    if limits is not None:
        trials = [limits]
    else:
        if min(peaks.values()) <= 0.0:
            return None
        # a first step is known to a few ulp of the angle it starts from
        rel = {'max_speed': 1e-8, 'max_accel': 1e-8,
               'max_jerk': max(1e-8, 16.0 * float(np.spacing(np.max(np.abs(r))))
                               / max(min(first_steps), 1e-300))}
        options = [_limit_candidates(peaks[k], reached[k], getattr(defaults, k), rel[k])
                   for k in _LIMITS]
        trials = []
        for v in options[0]:
            for a in options[1]:
                for j in options[2]:
                    try:
                        trials.append(ShaperParams(max_speed=v, max_accel=a, max_jerk=j, dt=dt))
                    except ParameterError:
                        continue
    tol = SETPOINT_TOLERANCE * travel
    best = None
    for lim in trials:
        targets, times, seen = [], [], True
        for s, p0, land in moves:
            if land is not None:
                target = float(r[land])
            else:
                target, seen = _last_target(r[s:], lim, p0, 1e-6 * tol)
            targets.append(target)
            # whole ns, as the stamps: 51 steps of 1 ms are 0.051 s, not 0.051000000000000004
            times.append(s * round(lim.dt * 1e9) / 1e9)
        err = float(np.max(np.abs(_shaped(targets, times, n, lim, initial) - r)))
        if best is None or err < best[0] - 1e-12 * travel:
            best = (err, lim, targets, times, seen)
        if err <= 1e-12 * travel or (not seen and err <= tol):
            # exact, or as exact as a target that is only bounded allows
            break
    err, lim, targets, times, seen = best
    if not err <= tol:
        return None
    return {'targets': tuple(targets), 'times': tuple(times), 'initial': float(initial),
            'max_speed': lim.max_speed, 'max_accel': lim.max_accel,
            'max_jerk': lim.max_jerk, 'dt': lim.dt,
            'reached': {k: reached[k] for k in _LIMITS},
            'last_target_seen': bool(seen), 'residual': err / travel}


def classify_reference(t, r):
    """
    Classify a reference signal from its samples alone.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times [s], relative to the start of the run.
    r : numpy.ndarray
        Reference angle [rad].

    Returns
    -------
    (str, dict, str)
        Profile name, its parameters (rad, Hz, s) and how it was recognised.

    """
    t = np.asarray(t, dtype=float)
    r = np.asarray(r, dtype=float)
    ok = np.isfinite(r)
    t, r = t[ok], r[ok]
    if r.size < 8:
        return 'unknown', {}, 'fewer than 8 reference samples'
    span = float(np.ptp(r))
    scale = max(span, 1e-300)
    if span <= 1e-12 * max(1.0, abs(float(r[0]))):
        return 'constant', {'value': float(r[0])}, 'reference constant'
    d = np.diff(r)
    jumps = np.flatnonzero(np.abs(d) > 0.5 * span)
    moving = np.flatnonzero(np.abs(d) > 1e-9 * scale)
    if jumps.size == 1 and moving.size == 1:
        k = int(jumps[0])
        return 'step', {'amplitude': float(r[k + 1] - r[k]), 'time': float(t[k + 1]),
                        'offset': float(r[k])}, 'one jump in the reference'
    moves = setpoint_moves(t, r)
    if moves is not None:
        return SETPOINT, moves, 'shaped moves between rests (targets at the rests, limits ' \
            'from the first steps and difference plateaus), regenerated by the core ' \
            f'setpoint shaper within {SETPOINT_TOLERANCE:g} of the travel'
    # ramp: a line after the reference starts moving
    first = int(moving[0]) if moving.size else 0
    tt, rr = t[first:], r[first:]
    if tt.size >= 4:
        coef = np.polyfit(tt - tt[0], rr, 1)
        resid = rr - np.polyval(coef, tt - tt[0])
        if np.sqrt(np.mean(resid ** 2)) < 1e-4 * scale:
            rate = float(coef[0])
            start = float(tt[0] - (coef[1] - r[0]) / rate) if first > 0 else float(t[0])
            return 'ramp', {'rate': rate, 'start': start, 'offset': float(r[0])}, \
                'linear fit of the reference (residual < 1e-4 of its range)'
    dt = float(np.median(np.diff(t)))
    x = r - np.mean(r)
    nfft = 1 << int(math.ceil(math.log2(max(16, 8 * x.size))))
    spec = np.abs(np.fft.rfft(x * np.hanning(x.size), nfft))
    freqs = np.fft.rfftfreq(nfft, dt)
    spec[0] = 0.0
    fp = float(freqs[int(np.argmax(spec))])
    if fp > 0.0 and fp * (t[-1] - t[0]) >= 2.0:
        f, fit = _refine_frequency(t, r, fp)
        if f is not None and fit.residual_rms < 0.02 * fit.amplitude:
            return 'sine', {'amplitude': float(fit.amplitude), 'frequency': f,
                            'offset': float(fit.offset)}, \
                'FFT peak refined by a least-squares sine fit (residual < 2 %)'
        faded = _faded_sine(t, r, fp)
        if faded is not None:
            return 'sine', faded, \
                'faded-in sine: frequency from the last half, fade-in length by least ' \
                'squares on the smooth-step envelope of core.signals.Sine (residual < 2 %)'
    tc, fi = _zero_crossing_freq(t, x)
    if fi.size >= 8 and fi.max() > 1.3 * fi.min():
        log = _log_chirp(t, r, tc, fi, span)
        lin = np.polyfit(tc - t[0], fi, 1)
        lin_rel = np.sqrt(np.mean((fi - np.polyval(lin, tc - t[0])) ** 2)) / np.mean(fi)
        if log is not None and lin_rel >= 0.01:
            return 'chirp', log, 'instantaneous frequency from zero crossings, log sweep ' \
                '(refined by least squares on the core signal)'
    if fi.size >= 8 and fi.max() > 1.3 * fi.min():
        coef = np.polyfit(tc - t[0], fi, 1)
        rel = np.sqrt(np.mean((fi - np.polyval(coef, tc - t[0])) ** 2)) / np.mean(fi)
        if rel < 0.05:
            duration = float(t[-1] - t[0])
            f0 = max(float(np.polyval(coef, 0.0)), 0.0)
            f1 = max(float(np.polyval(coef, duration)), 0.0)
            # refined on the core's chirp as the log sweep is (the zero crossings alone left
            # 17 % of the amplitude in the residual of a 1-20 Hz sweep)
            params, rms = _refit('chirp', {'method': 'linear', 'duration': duration},
                                 ('amplitude', 'f0', 'f1', 'offset', 'phase'),
                                 (0.5 * span, f0, f1, float(np.mean(r)), 0.0), t, r)
            if params is not None and rms < 0.02 * params['amplitude']:
                return 'chirp', params, 'instantaneous frequency from zero crossings, ' \
                    'linear sweep (refined by least squares on the core signal)'
            return 'chirp', {'amplitude': float(0.5 * span), 'f0': f0, 'f1': f1,
                             'duration': duration, 'method': 'linear',
                             'offset': float(np.mean(r))}, \
                'instantaneous frequency from zero crossings, linear sweep (not refined: ' \
                'the core chirp does not fit within 2 %)'
    if fp > 0.0 and fp * (t[-1] - t[0]) >= 2.0:
        multi = _multisine(t, r, spec, freqs)
        if multi is not None:
            return 'multisine', multi, 'FFT peaks refined by least squares on the core ' \
                'multisine (residual < 2 %)'
    stairs = _speed_stairs(t, r, span)
    if stairs is not None:
        return 'speed_stairs', stairs, 'speed plateaus, timing by least squares on the ' \
            'core speed stairs (residual < 0.1 % of the travel)'
    return 'unknown', {}, ('reference is not a constant, step, ramp, sine, chirp, multisine '
                           'or speed stairs')


def _controller_from_topics(data):
    for _, name, message, values in data.diagnostics:
        for key in ('controller', 'controller_kind', 'kind'):
            value = values.get(key)
            if value and value != 'None':
                return value, f'topics (/diagnostics key {key!r})'
    for _, name, message, values in data.diagnostics:
        for kind in CONTROLLER_KINDS:
            if kind in name:
                return kind, f'topics (/diagnostics status {name!r})'
    # the bag's name, then its folder's (`ehservo run` writes runs/<time>-<experiment>/bag)
    for where, name in (('bag name', data.name),
                        ("name of the bag's folder", Path(data.path).resolve().parent.name)):
        tokens = name.lower().replace('-', '_')
        for kind in CONTROLLER_KINDS:
            if kind in tokens:
                return kind, where
        if 'smc' in tokens:
            return 'smc', where
    return 'unknown', 'not found (no configuration, diagnostics or bag name)'


def _stored_setpoint_moves(exp, t, r):
    """Recover the moves of a stored setpoint run from its reference, with the stored limits."""
    if r is None:
        exp.notes.append('setpoint run without a reference topic: its moves are unknown')
        return
    stored = exp.params
    limits = ShaperParams(**{k: stored[k] for k in _LIMITS + ('dt',)})
    ok = np.isfinite(r)
    moves = setpoint_moves(np.asarray(t)[ok], np.asarray(r)[ok], limits=limits,
                           initial=stored['initial'])
    if moves is None:
        exp.notes.append("the reference is not the stored setpoint shaper's (targets set "
                         'while a move is under way, or other limits): its moves are unknown')
        return
    exp.params = moves
    exp.sources['profile'] += '; moves from the reference topic'


def _check_setpoint_topic(exp, data):
    """
    Cross-check the recovered targets with the ``/setpoint`` messages, when recorded.

    Never a source: a target equal to the angle at rest makes no move, one set while a move
    is under way may be overtaken, and one beyond the node's ``max_abs_target`` is rejected.
    """
    series = data.series.get('setpoint')
    if series is None or 'data' not in series.fields:
        return
    sent = [float(v) for v in series.fields['data'] if math.isfinite(v)]
    got = list(exp.params['targets'])
    if not exp.params.get('last_target_seen', True):
        got = got[:-1]
    it = iter(sent)
    if all(any(abs(g - s) <= 1e-12 * max(1.0, abs(g)) for s in it) for g in got):
        exp.notes.append(f'{series.topic}: the {len(got)} recovered target(s) are among the '
                         f'{len(sent)} sent, in order')
    else:
        exp.notes.append(f'{series.topic} disagrees with the reference: sent '
                         f'{[round(v, 9) for v in sent]}, recovered '
                         f'{[round(v, 9) for v in got]} (the reference is what was tracked)')


#: a constant reference is a step at t = 0 (``Step`` with ``time`` 0, the default) when the
#: first angle is farther from it than this [rad] and the angle then moves toward it
STEP_AT_START_RAD = 1e-6


def _step_at_start(data, params, how):
    """
    Return a constant reference as the ``step`` at t = 0 it is when the axis starts elsewhere.

    The command node's ``Step`` at its default ``time`` 0 publishes its final value from
    the first reference on: the reference alone is a constant, and only the joint states
    show the step (the step metrics take the first angle as the start, with or without
    the configuration). The offset, the angle before the step, is the first angle.
    """
    js = data.series.get('joint_states')
    theta = js.fields.get('position') if js is not None else None
    if theta is None or theta.size < 2 or not np.all(np.isfinite(theta[[0, -1]])):
        return 'constant', params, how
    value, start = params['value'], float(theta[0])
    gap = value - start
    if abs(gap) > STEP_AT_START_RAD and abs(value - float(theta[-1])) < 0.5 * abs(gap):
        return 'step', {'amplitude': gap, 'time': 0.0, 'offset': start}, \
            'reference constant from the first sample, the angle starting ' \
            f'{abs(gap):.3g} rad away and moving to it: a step at t = 0'
    return 'constant', params, how


def detect_experiment(data, t=None, r=None):
    """
    Return the :class:`Experiment` of a bag.

    Parameters
    ----------
    data : BagData
        The bag as read by :func:`bagdata.read_bag`.
    t, r : numpy.ndarray, optional
        Reference samples on the analysis time base (relative times) for detection from
        the topics when no configuration names the profile.

    """
    exp = Experiment()
    _from_config(data, exp)
    if exp.profile == SETPOINT and exp.sources['profile'].startswith('configuration'):
        _stored_setpoint_moves(exp, t, r)
    if 'profile' not in exp.sources:
        if r is None:
            exp.sources['profile'] = 'not found (no configuration, no reference topic)'
        else:
            profile, params, how = classify_reference(t, r)
            if profile == 'constant':
                profile, params, how = _step_at_start(data, params, how)
            exp.profile, exp.params = profile, params
            exp.sources['profile'] = f'topics ({how})'
    if exp.profile == SETPOINT and 'targets' in exp.params:
        _check_setpoint_topic(exp, data)
    if 'controller' not in exp.sources:
        exp.controller, exp.sources['controller'] = _controller_from_topics(data)
    exp.sources.setdefault('plant', 'default (reference plant; no stored plant configuration)')
    return exp
