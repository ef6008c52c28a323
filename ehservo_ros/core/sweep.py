"""
Offline sweeps: the seed's Table 4 (sine tracking vs frequency) and Table 5 (ramp).

Every sweep runs its plants as the columns of ONE batch (:func:`simulate`); when several
controllers take part, :class:`ColumnGroups` hands each its block of columns.

Sine sweep conventions (documented parameters):

* each plant starts on its reference's trajectory (:func:`trajectory_state`: angle, speed,
  the load pressure that carries the reference's torque and the spool opening that meters
  its flow), so the start-up transient is small; the sine has no fade-in;
* "settled" = after ``settle_time`` [s]; the fit (:func:`~ehservo_ros.core.metrics.
  tracking_error_at`) covers the last whole periods of at least ``window`` seconds and
  ``periods`` periods after that;
* a row passes double ten when |amplitude error| < 10 % and |phase error| < 10 deg AND the
  output is a sine: the RMS of the fit residual below ``max_distortion_pct`` % of the
  reference amplitude (a limit cycle or a saturating chatter is not tracking, even if the
  component at the excitation frequency happens to be right);
* the double-ten bandwidth is the sweep, then bisection to ``resolution``
  (:func:`~ehservo_ros.core.metrics.double_ten_bandwidth`).
"""

from dataclasses import dataclass
import math
from typing import Any, List, Optional, Sequence, Union

import numpy as np

from .closed_loop import simulate
from .controllers import ControllerConfig, CONTROLLERS, make_controller, ModelTerms
from .paramspec import ParameterError, update
from .plant_params import PlantParams

__all__ = [
    'DEG',
    'trajectory_state',
    'ColumnGroups',
    'SweepRow',
    'SweepResult',
    'RampRow',
    'config_for',
    'sine_sweep',
    'sweep_bandwidth',
    'actuator_limit_hz',
    'ramp_study',
]

DEG = math.pi / 180.0


def trajectory_state(plant_params: PlantParams, ref: Any) -> np.ndarray:
    """
    Return the plant state ``(5,)`` or ``(5, N)`` that is on the reference at its instant.

    ``theta = r``, ``omega = r'``, ``p_L = (J r'' + B r' + T_f(r')) / D_m`` and the spool at
    the opening that meters the flow ``D_m r' + C_tm p_L + p_L' / c_p`` at that pressure
    (reference sec. 1), its rate 0.
    """
    m = ModelTerms(plant_params)
    rd, rdd, rddd = (np.asarray(v, dtype=float) for v in (ref.rd, ref.rdd, ref.rddd))
    q, p = m.linear_flow(rd, rdd, rddd)
    tf = m.friction_torque(rd)
    p = p + tf / m.dm
    q = q + m.leakage * tf / m.dm
    hyd = plant_params.hydraulics
    g = np.sqrt(np.maximum(hyd.supply_pressure - np.sign(q) * p, 0.01 * hyd.supply_pressure)
                / hyd.rated_pressure_drop)
    xv = np.clip(q / (hyd.rated_flow * g), -1.0, 1.0)
    r = np.asarray(ref.r, dtype=float)
    return np.stack([r, rd, p, xv, np.zeros_like(xv)])


class ColumnGroups:
    """
    Several controllers over consecutive column blocks of one batch (a Controller).

    Parameters
    ----------
    controllers : sequence of Controller
        Each built for a batch of its block's size.
    sizes : sequence of int
        Number of columns of each block.

    """

    def __init__(self, controllers: Sequence[Any], sizes: Sequence[int]):
        self.controllers = list(controllers)
        edges = np.cumsum([0] + list(sizes))
        self.slices = [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]

    def reset(self) -> None:
        """Reset every controller."""
        for c in self.controllers:
            c.reset()

    def predict(self, k: int, t: float, ref: Any, future: Any = None) -> Optional[np.ndarray]:
        """
        Return the blocks' horizons (:class:`~.timing.CommandHorizon`) side by side.

        ``future`` is ignored: a batch of plants has no scalar reference to preview.
        """
        out = []
        for c, sl in zip(self.controllers, self.slices):
            r = type(ref)(r=ref.r[sl], rd=ref.rd[sl], rdd=ref.rdd[sl], rddd=ref.rddd[sl])
            out.append(c.predict(k, t, r))
        return None if out[0] is None else np.concatenate(out, axis=1)

    def update(self, t: float, meas: Any, ref: Any) -> np.ndarray:
        """Return the commands of all blocks, concatenated."""
        out = []
        for c, sl in zip(self.controllers, self.slices):
            m = type(meas)(angle=meas.angle[sl], speed=meas.speed[sl], torque=meas.torque[sl])
            r = type(ref)(r=ref.r[sl], rd=ref.rd[sl], rdd=ref.rdd[sl], rddd=ref.rddd[sl])
            out.append(np.asarray(c.update(t, m, r), dtype=float))
        return np.concatenate(out)


@dataclass(frozen=True)
class SweepRow:
    """One frequency of a sine sweep (seed Table 4 row)."""

    frequency_hz: float
    amplitude_error_pct: float
    phase_error_deg: float
    distortion_pct: float
    saturated_pct: float
    passes: bool

    def as_dict(self) -> dict:
        """Return the row as a JSON-ready dict."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True)
class SweepResult:
    """Double-ten bandwidth of one controller at one amplitude, with every tested row."""

    controller: str
    amplitude_deg: float
    bandwidth_hz: float
    rows: tuple
    f_limit_hz: Any = None

    def as_dict(self) -> dict:
        """Return the JSON form (keys: controller, amplitude_deg, bandwidth_hz, ...)."""
        out = {'controller': self.controller, 'amplitude_deg': self.amplitude_deg,
               'bandwidth_hz': self.bandwidth_hz}
        if self.f_limit_hz is not None:
            out['f_limit_hz'] = self.f_limit_hz
        out['rows'] = [r.as_dict() for r in self.rows]
        return out


def config_for(kind: str, config: Optional[ControllerConfig] = None, **overrides: Any
               ) -> ControllerConfig:
    """Return ``config`` (default: defaults) with ``kind`` and dotted ``overrides`` set."""
    if kind not in CONTROLLERS:
        raise ParameterError(f"parameter 'controller' = {kind!r} is not allowed: one of "
                             + ', '.join(repr(c) for c in CONTROLLERS))
    config = ControllerConfig() if config is None else config
    return update(config, {'kind': kind, **overrides})


def _duration(frequencies, settle_time, periods, window):
    return settle_time + max(window, periods / min(frequencies))


def sine_sweep(controllers: Union[str, Sequence[str]], frequencies: Sequence[float], *,
               amplitude_deg: float = 1.0, plant_params: Optional[PlantParams] = None,
               config: Optional[ControllerConfig] = None, settle_time: float = 0.5,
               periods: float = 3.0, window: float = 0.2, max_distortion_pct: float = 10.0,
               model_params: Optional[PlantParams] = None, timing: Any = None,
               hold: str = 'last') -> Any:
    """
    Run a sine sweep for one or several controllers in ONE batch; return rows per controller.

    Parameters
    ----------
    controllers : str or sequence of str or ControllerConfig
        Kinds (from :data:`CONTROLLERS`) or full configurations.
    frequencies : sequence of float
        Excitation frequencies [Hz].
    amplitude_deg : float
        Sine amplitude [deg].
    plant_params : PlantParams, optional
        The plant (default: the reference plant, quantisation on, 1 kHz).
    config : ControllerConfig, optional
        Base configuration for controllers given as kinds.
    settle_time, periods, window : float
        Settling time [s], minimum fitted periods and minimum fitted time [s].
    max_distortion_pct : float
        Residual RMS of the fit above which a row does not pass [% of amplitude].
    model_params : PlantParams, optional
        The plant the controllers are designed for (default ``plant_params``); a
        different one is a model-mismatch (robustness) study.
    timing : TimingModel or TimingParams, optional
        Real-time timing faults (:mod:`.timing`; the same events for every column); None:
        lockstep.
    hold : {'last', 'horizon', 'null'}
        The plant's rule for a missing command; ``'horizon'`` gives every controller its
        :class:`~.timing.CommandHorizon`.

    Returns
    -------
    dict
        ``{label: [SweepRow, ...]}`` in the order of ``frequencies``; the label is the kind.

    """
    from .metrics import double_ten, tracking_error_at
    from .signals import Sine
    plant_params = PlantParams() if plant_params is None else plant_params
    if isinstance(controllers, (str, ControllerConfig)):
        controllers = [controllers]
    configs = [c if isinstance(c, ControllerConfig) else config_for(c, config)
               for c in controllers]
    freqs = [float(f) for f in frequencies]
    if not freqs or min(freqs) <= 0.0:
        raise ParameterError(f"parameter 'frequencies' = {frequencies!r} is out of range: "
                             'allowed non-empty, each 0 < value')
    if not amplitude_deg > 0.0:
        raise ParameterError(f"parameter 'amplitude_deg' = {amplitude_deg!r} is out of "
                             'range: allowed 0 < value')
    amp = amplitude_deg * DEG
    nf = len(freqs)
    signals = [Sine(amplitude=amp, frequency=f) for f in freqs] * len(configs)
    dt = plant_params.integrator.step
    model_params = plant_params if model_params is None else model_params
    ctl = ColumnGroups([make_controller(c, model_params, dt=dt, batch=nf) for c in configs],
                       [nf] * len(configs))
    from .closed_loop import reference_at
    x0 = trajectory_state(plant_params, reference_at(signals, 0.0))
    duration = _duration(freqs, settle_time, periods, window)
    kw = {}
    if timing is not None:
        from .timing import CommandHorizon, TimingModel, TimingParams
        if isinstance(timing, TimingParams):
            timing = TimingModel(timing, dt)
        kw = {'timing': timing, 'hold': hold}
        if hold == 'horizon':
            kw['horizon'] = ColumnGroups([CommandHorizon(c, model_params, dt=dt, batch=nf)
                                          for c in configs], [nf] * len(configs))
    res = simulate(plant_params, ctl, signals, duration, x0=x0, **kw)
    out = {}
    u_max = plant_params.hydraulics.command_limit
    settled = res.t >= settle_time - 1e-12
    for i, c in enumerate(configs):
        rows = []
        for j, f in enumerate(freqs):
            col = i * nf + j
            tr = tracking_error_at(res.t, res.r[col], res.theta[col], f,
                                   settle_time=settle_time)
            dist = 100.0 * float(tr.out_fit.residual_rms) / amp
            sat = 100.0 * float(np.mean(np.abs(res.u[col, settled]) >= u_max * (1 - 1e-9)))
            a, p = float(tr.amplitude_error_pct), float(tr.phase_error_deg)
            ok = bool(double_ten(a, p)) and dist < max_distortion_pct
            rows.append(SweepRow(f, a, p, dist, sat, ok))
        out[c.kind if len({x.kind for x in configs}) == len(configs) else i] = rows
    return out


def actuator_limit_hz(plant_params: PlantParams, amplitude_deg: float) -> float:
    """Return the actuator's sine-tracking limit [Hz] (:func:`.envelope.frequency_limit`)."""
    from .envelope import frequency_limit
    return round(float(frequency_limit(plant_params, amplitude_deg * DEG)), 2)


def sweep_bandwidth(controller: str, *, amplitude_deg: float = 1.0, f_min: float = 1.0,
                    f_max: float = 30.0, f_step: float = 1.0, resolution: float = 0.1,
                    plant_params: Optional[PlantParams] = None,
                    config: Optional[ControllerConfig] = None, **sweep_kw: Any
                    ) -> 'SweepResult':
    """
    Return the :class:`SweepResult` of one controller: sweep in one batch, then bisection.

    Keywords are those of :func:`sine_sweep` (``settle_time``, ``periods``, ...).
    """
    from .metrics import double_ten_bandwidth
    plant_params = PlantParams() if plant_params is None else plant_params
    cfg = controller if isinstance(controller, ControllerConfig) else \
        config_for(controller, config)
    cache = {}

    def evaluate(freqs):
        rows = next(iter(sine_sweep(cfg, freqs, amplitude_deg=amplitude_deg,
                                    plant_params=plant_params, **sweep_kw).values()))
        out = []
        for row in rows:
            cache[row.frequency_hz] = row
            # a distorted output fails whatever its fundamental says (module text)
            out.append((row.amplitude_error_pct, row.phase_error_deg) if
                       row.distortion_pct < sweep_kw.get('max_distortion_pct', 10.0)
                       else (math.nan, math.nan))
        return out

    bw = double_ten_bandwidth(evaluate, f_min=f_min, f_max=f_max, f_step=f_step,
                              resolution=resolution)
    rows = tuple(cache[r.frequency_hz] for r in bw.rows)
    return SweepResult(controller=cfg.kind, amplitude_deg=float(amplitude_deg),
                       bandwidth_hz=float(bw.bandwidth_hz), rows=rows,
                       f_limit_hz=actuator_limit_hz(plant_params, amplitude_deg))


@dataclass(frozen=True)
class RampRow:
    """Ramp tracking of one controller (seed Table 5 row), errors in ``unit``."""

    controller: str
    friction_feedforward: bool
    unit: str
    mse: float
    mae: float
    rmse: float
    mape: float
    max_abs_error: float
    creep: bool
    reversals: int
    stalls: int
    min_speed_ratio: float
    max_speed_ratio: float

    def as_dict(self) -> dict:
        """Return the row as a JSON-ready dict."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def ramp_study(controllers: Sequence[str] = CONTROLLERS, *, rate_deg_s: float = 0.001,
               duration: float = 5.0, skip_time: float = 1.0,
               plant_params: Optional[PlantParams] = None,
               config: Optional[ControllerConfig] = None, unit: str = 'deg',
               friction_ff: Sequence[bool] = (True, False),
               model_params: Optional[PlantParams] = None) -> List['RampRow']:
    """
    Track a ramp with every controller, friction feed-forward on and off, in ONE batch.

    Parameters
    ----------
    controllers : sequence of str
        Kinds.
    rate_deg_s : float
        Ramp speed [deg/s] (seed: 0.001).
    duration, skip_time : float
        Simulated time and start-up excluded from the metrics [s].
    plant_params : PlantParams, optional
        The plant.
    config : ControllerConfig, optional
        Base configuration.
    unit : {'deg', 'rad'}
        Unit of the error metrics.
    friction_ff : sequence of bool
        Feed-forward settings to run.
    model_params : PlantParams, optional
        The plant the controllers are designed for (default ``plant_params``).

    Returns
    -------
    list of RampRow

    """
    from .metrics import creep_metrics, ramp_metrics
    from .signals import Ramp
    plant_params = PlantParams() if plant_params is None else plant_params
    cases = [(k, ff) for k in controllers for ff in friction_ff]
    cfgs = [config_for(k, config, **{f'{k}.friction_feedforward': bool(ff)})
            for k, ff in cases]
    dt = plant_params.integrator.step
    model_params = plant_params if model_params is None else model_params
    ctl = ColumnGroups([make_controller(c, model_params, dt=dt, batch=1) for c in cfgs],
                       [1] * len(cfgs))
    rate = rate_deg_s * DEG
    res = simulate(plant_params, ctl, [Ramp(rate=rate)] * len(cfgs), duration)
    scale = 1.0 / DEG if unit == 'deg' else 1.0
    rows = []
    for i, (k, ff) in enumerate(cases):
        rm = ramp_metrics(res.t, res.r[i] * scale, res.theta[i] * scale, unit=unit,
                          skip_time=skip_time)
        cm = creep_metrics(res.t, res.speed[i], expected_speed=rate, skip_time=skip_time)
        rows.append(RampRow(k, bool(ff), unit, float(rm.mse), float(rm.mae), float(rm.rmse),
                            float(rm.mape), float(rm.max_abs_error), bool(cm.creep),
                            cm.reversals, cm.stalls, cm.min_ratio, cm.max_ratio))
    return rows
