"""
The friction experiment: steady-speed ``(speed, torque)`` points from time series.

The seed (sec. 3.2) measures friction by holding the motor at a series of constant speeds and
reading the load pressure: at steady speed the torque balance (seed eq. 3) leaves
``D_m p_L = B_m omega + T_f(omega)`` (no acceleration, no load), and the seed takes the
whole hydraulic torque as friction, ``T_f = dP * D_m`` (seed eq. 9). So a model identified
from these points **includes the viscous term** ``B_m omega`` (eq. 8's ``k6 qd`` absorbs it);
:func:`compare_to_truth` reports the error against both ``T_f`` and ``T_f + B_m omega``, and
``viscous_damping`` in :func:`extract_points` subtracts a known ``B_m`` when wanted.

Numpy (and scipy.ndimage) only: no bag I/O here (:mod:`ehservo_ros.cli.friction_points` reads
bags), no ROS.

Windows of each constant speed come from the stair schedule (:func:`stair_windows`, from a
:class:`~ehservo_ros.core.signals.SpeedStairs`) or are detected in the measured speed
(:func:`detect_plateaus`). Each window is then judged (:func:`extract_points`) by documented
thresholds (:class:`ExtractionSettings`) and averaged into a :class:`FrictionPoint`.
"""

from dataclasses import dataclass, field
import math
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
from numpy.typing import ArrayLike

from .friction import friction_torque, FrictionParams, RAD_TO_DEG
from .paramspec import param, ParameterError, validate

__all__ = [
    'ExtractionSettings',
    'FrictionPoint',
    'ExtractionResult',
    'TruthComparison',
    'stair_windows',
    'detect_plateaus',
    'extract_points',
    'compare_to_truth',
    'run_offline_experiment',
    'feedforward_comparison',
    'DEFAULT_SPEEDS_DEG_S',
]

# Ten speeds over Table 2's range (0.027 .. 1 deg/s), both directions in the experiment.
DEFAULT_SPEEDS_DEG_S = (0.03, 0.06, 0.09, 0.11, 0.2, 0.4, 0.55, 0.7, 0.85, 1.0)


@dataclass(frozen=True)
class ExtractionSettings:
    """
    How a constant-speed window becomes a friction point, and when it is rejected.

    A window keeps its samples from ``settle_fraction`` of its length on (the pressure that
    carries friction builds after each speed change). The kept part is rejected when:

    * fewer than ``min_samples`` samples remain;
    * ``|mean speed| < min_speed`` (at rest the torque is anywhere inside the stiction band);
    * the speed's coefficient of variation ``std / |mean|`` exceeds ``max_speed_cv``
      (stick-slip, a limit cycle);
    * the speed drifts: the means of the two halves differ by more than ``max_speed_drift``
      of the mean speed plus three standard errors of that difference (not settled; an
      acceleration puts ``J_t omega'`` into the torque);
    * the torque drifts: the halves' means differ by more than ``max_torque_drift`` plus
      three standard errors (the standard errors: white sensor noise alone does not reject);
    * with a scheduled speed: ``|mean - scheduled| > max_speed_error * |scheduled|``
      (the controller did not hold the commanded speed).
    """

    settle_fraction: float = param(0.5, 'share of each window dropped at its start', '-',
                                   low=0.0, high=1.0, high_open=True)
    min_samples: int = param(50, 'fewest samples in the kept part of a window', '-',
                             low=2, high=10 ** 9)
    min_speed: float = param(1e-6, 'smallest |mean speed| of a point', 'rad/s',
                             low=0.0, high=1e3, low_open=True)
    max_speed_cv: float = param(0.05, 'largest std / |mean| of the speed', '-',
                                low=0.0, high=100.0, low_open=True)
    max_speed_drift: float = param(0.01, 'largest change of the mean speed between the two '
                                   'halves, relative to the mean speed', '-',
                                   low=0.0, high=100.0, low_open=True)
    max_torque_drift: float = param(0.02, 'largest change of the mean torque between the two '
                                    'halves (beyond 3 standard errors)', 'N*m',
                                    low=0.0, high=1e5, low_open=True)
    max_speed_error: float = param(0.05, 'largest |mean - scheduled| / |scheduled| speed', '-',
                                   low=0.0, high=100.0, low_open=True)


@dataclass(frozen=True)
class FrictionPoint:
    """
    One constant-speed window, averaged.

    Attributes
    ----------
    speed : float
        Mean measured speed [rad/s].
    torque : float
        Mean hydraulic torque ``D_m p_L`` [N*m] (minus ``B_m omega`` if asked).
    speed_std, torque_std : float
        Standard deviations over the kept samples [rad/s], [N*m].
    t_start, t_end : float
        Kept part of the window [s].
    n : int
        Kept samples.
    scheduled_speed : float
        The commanded speed [rad/s] (NaN when detected).
    steady : bool
        Passed every check of :class:`ExtractionSettings`.
    reason : str
        Why it was rejected ('' when steady).

    """

    speed: float
    torque: float
    speed_std: float
    torque_std: float
    t_start: float
    t_end: float
    n: int
    scheduled_speed: float
    steady: bool
    reason: str = ''

    @property
    def speed_deg_s(self) -> float:
        """Mean speed [deg/s], the friction model's unit."""
        return self.speed * RAD_TO_DEG

    def as_dict(self) -> dict:
        """Return a JSON-ready dict (speeds in rad/s and deg/s)."""
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        out['speed_deg_s'] = self.speed_deg_s
        out['speed_std_deg_s'] = self.speed_std * RAD_TO_DEG
        if math.isnan(self.scheduled_speed):
            out['scheduled_speed'] = None
        return out


@dataclass(frozen=True)
class ExtractionResult:
    """The points of one or more runs: ``points`` (all windows) and the accepted ones."""

    points: tuple
    settings: ExtractionSettings = field(default_factory=ExtractionSettings)

    @property
    def steady(self) -> Tuple['FrictionPoint', ...]:
        """Return the accepted points."""
        return tuple(p for p in self.points if p.steady)

    @property
    def rejected(self) -> Tuple['FrictionPoint', ...]:
        """Return the rejected points."""
        return tuple(p for p in self.points if not p.steady)

    def arrays(self) -> Tuple[np.ndarray, np.ndarray]:
        """Return ``(speed [deg/s], torque [N*m])`` of the accepted points, for ``identify``."""
        pts = self.steady
        return (np.array([p.speed_deg_s for p in pts], dtype=float),
                np.array([p.torque for p in pts], dtype=float))

    def __add__(self, other):
        """Join the points of two results (the settings of the first are kept)."""
        return ExtractionResult(self.points + other.points, self.settings)


def stair_windows(stairs: Any) -> List[Tuple[float, float, float]]:
    """
    Return ``[(t0, t1, speed)]``: the dwell of each stair of a ``SpeedStairs`` [s], [rad/s].

    The schedule of :class:`~ehservo_ros.core.signals.SpeedStairs`: the first transition
    starts at ``start``; each speed is reached after ``transition`` and held ``dwell``.
    """
    out = []
    t = float(stairs.start)
    for v in stairs.speeds:
        t += stairs.transition
        out.append((t, t + stairs.dwell, float(v)))
        t += stairs.dwell
    return out


def _check_series(t, speed, torque):
    t = np.asarray(t, dtype=float).ravel()
    w = np.asarray(speed, dtype=float).ravel()
    tq = np.asarray(torque, dtype=float).ravel()
    if not (t.shape == w.shape == tq.shape):
        raise ParameterError(f"parameters 't', 'speed', 'torque' have {t.size}, {w.size}, "
                             f'{tq.size} samples: allowed the same number')
    if t.size < 2:
        raise ParameterError(f"parameter 't' has {t.size} samples: allowed >= 2")
    if not (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0.0)):
        raise ParameterError("parameter 't' must be finite and strictly increasing")
    return t, w, tq


def detect_plateaus(t: ArrayLike, speed: ArrayLike, *, window: float = 0.2,
                    tolerance: float = 0.02, min_speed: float = 1e-5,
                    min_duration: float = 0.3) -> List[Tuple[float, float, float]]:
    """
    Find the constant-speed windows of a run from the measured speed alone.

    A sample is *steady* when the speed, averaged over ``window / 10`` to take out sample
    noise, stays within ``tolerance * |local mean|`` (plus ``tolerance * min_speed``) over
    the ``window`` [s] around it and ``|local mean| >= min_speed``; runs of steady samples
    lasting ``min_duration`` [s] with one sign are the plateaus.

    Returns
    -------
    list of tuple
        ``[(t0, t1, nan)]`` (no scheduled speed), in time order.

    """
    from scipy.ndimage import maximum_filter1d, minimum_filter1d, uniform_filter1d
    t = np.asarray(t, dtype=float).ravel()
    w = np.asarray(speed, dtype=float).ravel()
    if t.shape != w.shape or t.size < 2:
        raise ParameterError("parameters 't' and 'speed' must have the same length >= 2")
    for name, value in (('window', window), ('tolerance', tolerance),
                        ('min_speed', min_speed), ('min_duration', min_duration)):
        if not (math.isfinite(value) and value > 0.0):
            raise ParameterError(f'parameter {name!r} = {value!r} is out of range: allowed '
                                 '0 < value')
    dt = float(np.median(np.diff(t)))
    n_win = max(3, int(round(window / dt)))
    smooth = uniform_filter1d(w, max(1, n_win // 10), mode='nearest')
    hi = maximum_filter1d(smooth, n_win, mode='nearest')
    lo = minimum_filter1d(smooth, n_win, mode='nearest')
    mean = uniform_filter1d(smooth, n_win, mode='nearest')
    steady = ((hi - lo) <= tolerance * (np.abs(mean) + min_speed)) & \
        (np.abs(mean) >= min_speed)
    sgn = np.sign(mean) * steady
    out = []
    k = 0
    n = t.size
    while k < n:
        if sgn[k] == 0:
            k += 1
            continue
        j = k
        while j + 1 < n and sgn[j + 1] == sgn[k]:
            j += 1
        if t[j] - t[k] >= min_duration:
            out.append((float(t[k]), float(t[j]), math.nan))
        k = j + 1
    return out


def _judge(w, tq, scheduled, s):
    n = w.size
    if n < s.min_samples:
        return f'{n} samples < min_samples {s.min_samples}'
    m = float(np.mean(w))
    if abs(m) < s.min_speed:
        return f'|mean speed| {abs(m):.3g} rad/s < min_speed {s.min_speed:g}'
    cv = float(np.std(w)) / abs(m)
    if cv > s.max_speed_cv:
        return f'speed std/|mean| {cv:.3g} > max_speed_cv {s.max_speed_cv:g} (not steady)'
    h = n // 2

    def halves(x):
        # change of the mean between the halves, and the standard error of that change
        d = abs(float(np.mean(x[h:]) - np.mean(x[:h])))
        return d, math.sqrt(float(np.var(x[:h])) / h + float(np.var(x[h:])) / (n - h))

    dw, se_w = halves(w)
    if dw > s.max_speed_drift * abs(m) + 3.0 * se_w:
        return (f'speed drift {dw / abs(m):.3g} of the mean > max_speed_drift '
                f'{s.max_speed_drift:g} + 3 standard errors ({3 * se_w / abs(m):.2g})')
    dtq, se = halves(tq)
    if dtq > s.max_torque_drift + 3.0 * se:
        return (f'torque drift {dtq:.3g} N*m > max_torque_drift {s.max_torque_drift:g} '
                f'+ 3 standard errors ({3 * se:.2g})')
    if not math.isnan(scheduled):
        err = abs(m - scheduled) / abs(scheduled) if scheduled != 0.0 else math.inf
        if err > s.max_speed_error:
            return (f'mean speed off the scheduled {scheduled:.4g} rad/s by {err:.3g} '
                    f'> max_speed_error {s.max_speed_error:g}')
    return ''


def extract_points(t: np.ndarray, speed: np.ndarray, torque: np.ndarray,
                   windows: Optional[Sequence[Tuple[float, float, float]]] = None, *,
                   settings: 'ExtractionSettings' = ExtractionSettings(),
                   viscous_damping: float = 0.0,
                   detect: Optional[Mapping[str, Any]] = None
                   ) -> 'ExtractionResult':
    """
    Average the settled part of each constant-speed window into friction points.

    Parameters
    ----------
    t, speed, torque : array_like
        One run: time [s], measured speed [rad/s], hydraulic torque ``D_m p_L`` [N*m]
        (the ``effort`` of ``/joint_states``).
    windows : sequence of tuple, optional
        ``(t0, t1, scheduled_speed)`` per window (:func:`stair_windows`; the speed may be
        NaN); default: :func:`detect_plateaus` on ``speed`` with the keywords ``detect``.
    settings : ExtractionSettings
        Settle share and rejection thresholds.
    viscous_damping : float
        A known ``B_m`` [N*m*s/rad] whose ``B_m omega`` is subtracted from the torque (0:
        the seed's ``T_f = dP * D_m``, eq. 9, which keeps it in the friction model).
    detect : dict, optional
        Keywords of :func:`detect_plateaus`.

    Returns
    -------
    ExtractionResult

    """
    validate(settings)
    t, w, tq = _check_series(t, speed, torque)
    if not (math.isfinite(viscous_damping) and viscous_damping >= 0.0):
        raise ParameterError(f"parameter 'viscous_damping' = {viscous_damping!r} is out of "
                             'range: allowed 0 <= value')
    if windows is None:
        windows = detect_plateaus(t, w, **(detect or {}))
    points = []
    for t0, t1, sched in windows:
        if not t1 > t0:
            raise ParameterError(f'window ({t0!r}, {t1!r}): allowed t0 < t1')
        ts = t0 + settings.settle_fraction * (t1 - t0)
        m = (t >= ts) & (t < t1)
        ws = w[m]
        # seed eq. 9: T_f = dP * D_m (the hydraulic torque at steady speed)
        tf = tq[m] - viscous_damping * ws
        sched = float(sched) if sched is not None else math.nan
        reason = _judge(ws, tf, sched, settings)
        ok = ws.size > 0
        points.append(FrictionPoint(
            speed=float(np.mean(ws)) if ok else math.nan,
            torque=float(np.mean(tf)) if ok else math.nan,
            speed_std=float(np.std(ws)) if ok else math.nan,
            torque_std=float(np.std(tf)) if ok else math.nan,
            t_start=float(ts), t_end=float(t1), n=int(ws.size), scheduled_speed=sched,
            steady=not reason, reason=reason))
    return ExtractionResult(tuple(points), settings)


@dataclass(frozen=True)
class TruthComparison:
    """
    An identified friction model against the simulated plant's true friction.

    Errors are ``model - truth`` [N*m] over ``n_grid`` speeds evenly spread over the measured
    range ``[q_min, q_max]`` [deg/s] (one direction; the model is odd), and at ``q_slow``
    [deg/s]. ``*_tf``: against ``T_f``; ``*_tf_b``: against ``T_f + B_m omega`` (what the
    experiment measures).
    """

    q_min: float
    q_max: float
    n_grid: int
    rmse_tf: float
    max_tf: float
    rmse_tf_b: float
    max_tf_b: float
    q_slow: float
    model_slow: float
    truth_slow_tf: float
    truth_slow_tf_b: float

    def as_dict(self) -> dict:
        """Return a JSON-ready dict."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def compare_to_truth(params: FrictionParams, true_friction: FrictionParams = FrictionParams(),
                     viscous_damping: float = 1.0, *, q_min: float = 0.03, q_max: float = 1.0,
                     n_grid: int = 200, q_slow: float = 0.001) -> 'TruthComparison':
    """
    Compare identified ``params`` with the true ``T_f`` and ``T_f + B_m omega``.

    Parameters
    ----------
    params, true_friction : FrictionParams
        Identified and true model (speed in deg/s, seed eq. 8).
    viscous_damping : float
        The plant's ``B_m`` [N*m*s/rad].
    q_min, q_max : float
        Measured speed range [deg/s] (``q_min > 0``).
    n_grid : int
        Speeds evaluated in the range.
    q_slow : float
        Extra speed [deg/s] (the seed's ramp: 0.001 deg/s), below the measured range.

    Returns
    -------
    TruthComparison

    """
    if not (0.0 < q_min < q_max and math.isfinite(q_max)):
        raise ParameterError(f"parameters 'q_min' = {q_min!r}, 'q_max' = {q_max!r}: allowed "
                             '0 < q_min < q_max')
    q = np.linspace(q_min, q_max, int(n_grid))
    w = q / RAD_TO_DEG
    model = friction_torque(w, params)
    tf = friction_torque(w, true_friction)
    tf_b = tf + viscous_damping * w
    ws = q_slow / RAD_TO_DEG
    tfs = float(friction_torque(ws, true_friction))
    return TruthComparison(
        q_min=float(q_min), q_max=float(q_max), n_grid=int(n_grid),
        rmse_tf=float(np.sqrt(np.mean((model - tf) ** 2))),
        max_tf=float(np.max(np.abs(model - tf))),
        rmse_tf_b=float(np.sqrt(np.mean((model - tf_b) ** 2))),
        max_tf_b=float(np.max(np.abs(model - tf_b))),
        q_slow=float(q_slow), model_slow=float(friction_torque(ws, params)),
        truth_slow_tf=tfs, truth_slow_tf_b=tfs + viscous_damping * ws)


def run_offline_experiment(speeds_deg_s: Sequence[float] = DEFAULT_SPEEDS_DEG_S, *,
                           both_directions: bool = True, dwell: float = 1.0,
                           transition: float = 0.2, controller: str = 'smc_plus',
                           plant_params: Any = None,
                           settings: 'ExtractionSettings' = ExtractionSettings(),
                           viscous_damping: float = 0.0) -> Any:
    """
    Run the friction experiment through the offline closed loop and extract the points.

    Each speed is one plant of a batch (a one-stair ``SpeedStairs``: rest, ``transition``,
    ``dwell`` at the speed, back to rest), which is the same physics as one long stair
    sequence and runs in the time of one stair. The controller is built for the plant
    itself (its friction model is the truth; the measured torque does not depend on it at
    steady speed, only how well the speed is held does).

    Returns
    -------
    ExtractionResult

    """
    from .closed_loop import simulate
    from .plant_params import PlantParams
    from .signals import SpeedStairs
    plant_params = PlantParams() if plant_params is None else plant_params
    q = [float(v) for v in speeds_deg_s]
    if both_directions:
        q = q + [-v for v in q]
    if not q or any(v == 0.0 or not math.isfinite(v) for v in q):
        raise ParameterError(f"parameter 'speeds_deg_s' = {speeds_deg_s!r}: allowed a "
                             'non-empty list of finite non-zero speeds [deg/s]')
    signals = [SpeedStairs(speeds=(v / RAD_TO_DEG,), dwell=dwell, transition=transition)
               for v in q]
    res = simulate(plant_params, controller, signals, 2 * transition + dwell)
    points = ()
    for i, sig in enumerate(signals):
        points += extract_points(res.t, res.speed[i], res.torque[i], stair_windows(sig),
                                 settings=settings, viscous_damping=viscous_damping).points
    return ExtractionResult(points, settings)


def feedforward_comparison(identified: Union[FrictionParams, Dict[str, FrictionParams]], *,
                           plant_params: Any = None,
                           controllers: Sequence[str] = ('smc_plus', 'smc_paper'),
                           ramp_rate_deg_s: float = 0.001, ramp_duration: float = 5.0,
                           ramp_skip: float = 1.0, sine_frequency: float = 15.0,
                           amplitude_deg: float = 1.0, settle_time: float = 0.5,
                           periods: float = 3.0, window: float = 0.2) -> Any:
    """
    Close the loop with the identified friction model, the true one, and none.

    For each controller kind and each model: the ramp (seed Table 5: RMSE in deg, creep) and
    the sine (seed Table 4: amplitude and phase error) on the plant ``plant_params``.
    ``identified``: the controller's model is the plant with ``friction = identified``
    (feed-forward and acceleration estimate); ``true``: the plant itself; ``none``: no
    friction model in the controller (feed-forward off, estimate without ``T_f``).
    ``identified`` may also be a mapping ``{label: FrictionParams}`` (several identified
    models, one row each). All runs of one experiment (ramp, sine) are one batch.

    Returns
    -------
    list of dict
        Keys ``controller, friction_model, ramp_rmse_deg, ramp_max_error_deg, creep,
        min_speed_ratio, max_speed_ratio, sine_amplitude_error_pct, sine_phase_error_deg``.

    """
    from dataclasses import replace

    from .closed_loop import reference_at, simulate
    from .controllers import make_controller
    from .metrics import creep_metrics, ramp_metrics, tracking_error_at
    from .plant_params import PlantParams
    from .signals import DEG, Ramp, Sine
    from .sweep import ColumnGroups, config_for, trajectory_state
    plant_params = PlantParams() if plant_params is None else plant_params
    if isinstance(identified, FrictionParams):
        identified = {'identified': identified}
    if not (isinstance(identified, dict) and identified
            and all(isinstance(v, FrictionParams) for v in identified.values())):
        raise ParameterError(f"parameter 'identified' = {identified!r}: allowed a "
                             'FrictionParams or a non-empty {label: FrictionParams}')
    models = [(label, replace(plant_params, friction=validate(fp)), True)
              for label, fp in identified.items()]
    models += [('true', plant_params, True), ('none', plant_params, False)]
    cases = []
    for kind in controllers:
        for label, model, ff in models:
            cfg = config_for(kind, None, **{f'{kind}.friction_feedforward': ff,
                                            'estimator.friction_model': ff})
            cases.append((kind, label, model, cfg))
    dt = plant_params.integrator.step

    def controllers_for():
        return ColumnGroups([make_controller(c, m, dt=dt, batch=1) for _, _, m, c in cases],
                            [1] * len(cases))

    rate = ramp_rate_deg_s * DEG
    ramp = simulate(plant_params, controllers_for(), [Ramp(rate=rate)] * len(cases),
                    ramp_duration)
    sines = [Sine(amplitude=amplitude_deg * DEG, frequency=sine_frequency)] * len(cases)
    x0 = trajectory_state(plant_params, reference_at(sines, 0.0))
    sine = simulate(plant_params, controllers_for(), sines,
                    settle_time + max(window, periods / sine_frequency), x0=x0)
    rows = []
    for i, (kind, label, _, _) in enumerate(cases):
        rm = ramp_metrics(ramp.t, ramp.r[i] / DEG, ramp.theta[i] / DEG, unit='deg',
                          skip_time=ramp_skip)
        cm = creep_metrics(ramp.t, ramp.speed[i], expected_speed=rate, skip_time=ramp_skip)
        tr = tracking_error_at(sine.t, sine.r[i], sine.theta[i], sine_frequency,
                               settle_time=settle_time)
        rows.append({
            'controller': kind, 'friction_model': label,
            'ramp_rmse_deg': float(rm.rmse), 'ramp_max_error_deg': float(rm.max_abs_error),
            'creep': bool(cm.creep), 'min_speed_ratio': float(cm.min_ratio),
            'max_speed_ratio': float(cm.max_ratio),
            'sine_amplitude_error_pct': float(tr.amplitude_error_pct),
            'sine_phase_error_deg': float(tr.phase_error_deg)})
    return rows
