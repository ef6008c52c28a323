"""
The seed's machine: a plant calibrated to the seed's own Table 4 PID row.

The seed (Wang, Bai, Feng 2023) prints its linear model, seed eq. 27 with
``f(x2, x3) = -5852 x2 - 30 x3``, the friction of seed eq. 8 / Table 1 and its PID gains,
but not the input gain ``b``, its valve model or the period of its Simulink S-function. This
module builds the seed plant from the reference plant's physics (which gives 5852 and 30
exactly, ``shared/reference-plant.md`` sec. 2) and identifies those three unknowns by least
squares against the seed's Table 4 PID row, run through the same offline closed loop as
``ehservo sweep`` (:func:`~ehservo_ros.core.sweep.sine_sweep`), friction on:

* ``b`` [rad/(s^3 V)], through the amplifier gain ``K_a`` (``b`` is proportional to it);
* the valve lag ``tau_v = 2 z_sv / w_sv`` [s] of the second-order servo valve (``z_sv`` fixed
  at the reference's 0.7; ``tau_v`` at its lower bound is the seed's "proportional link K",
  sec. 2 of the seed: the valve made ideal);
* the control period = plant step ``T`` [s], from :data:`PERIODS` (a grid: a period is not a
  continuous unknown of a sampled loop), each with its own fit of the two above.

Fixed by the seed, not fitted: eq. 27 as it is linear, so the orifice is linearised (seed
eq. 1, ``Q_L = K_q x_v``): the supply pressure is raised to ``SEED_SUPPLY_PRESSURE`` with the
rated flow lowered so that ``K_q`` (and so ``b``) is unchanged, which keeps the orifice factor
``sqrt(1 - p_L / P_s)`` within 0.5 % of 1 at the 9 MPa a 1 deg 16 Hz sine needs. Friction
enters the torque balance where the physics puts it. Nothing is fitted per frequency.

Residuals are in the units of the issue's targets: amplitude error in points of %, phase
error in deg (the seed prints phase magnitudes; its text says both controllers lag, so the
seed's phase errors are read as negative).
"""

from dataclasses import dataclass, field
import math
from typing import Any, Dict

import numpy as np

from .linear import linearize
from .paramspec import ParameterError, update
from .plant_params import PlantParams

__all__ = [
    'SEED_TABLE4',
    'SEED_FREQUENCIES',
    'SEED_SUPPLY_PRESSURE',
    'PERIODS',
    'VALVE_LAG_MIN',
    'VALVE_LAG_MAX',
    'seed_plant',
    'seed_residuals',
    'CalibrationFit',
    'Calibration',
    'calibrate_seed',
    'SMC_READINGS',
    'smc_readings',
    'LinearBound',
    'linear_smc_bound',
]

# seed Table 4 (1 deg sines): frequency -> {family: (amplitude error %, phase error deg)},
# signs as read here: PID overshoots, SMC decays (seed sec. 5.2), both lag
SEED_TABLE4 = {
    13.0: {'PID': (7.1, -5.381), 'SMC': (-3.5, -1.872)},
    14.0: {'PID': (11.8, -5.542), 'SMC': (-5.9, -3.526)},
    15.0: {'PID': (16.1, -5.758), 'SMC': (-8.6, -4.858)},
    16.0: {'PID': (20.0, -5.937), 'SMC': (-11.3, -6.333)},
}
SEED_FREQUENCIES = tuple(SEED_TABLE4)

# the largest supply pressure HydraulicParams accepts: orifice linear within 0.5 % at 9 MPa
SEED_SUPPLY_PRESSURE = 1.0e9

# candidate control periods (= plant steps) of the seed's S-function [s]
PERIODS = (1.0e-3, 5.0e-4, 2.0e-4, 1.0e-4)

# valve lag bounds [s]: 2 * 0.7 / 1e5 rad/s (ideal to within 14 us) .. 2 * 0.7 / 280 rad/s
VALVE_LAG_MIN = 2.0 * 0.7 / 1.0e5
VALVE_LAG_MAX = 5.0e-3

# inner integration step the seed plant is kept at (or below) [s]
_INNER_STEP = 1.0e-4


def seed_plant(b: float, valve_lag: float, period: float, *, base: Any = None) -> Any:
    """
    Return the seed plant's :class:`PlantParams` for the three calibrated unknowns.

    Parameters
    ----------
    b : float
        Input gain of seed eq. 27 [rad/(s^3 V)].
    valve_lag : float
        ``2 z_sv / w_sv`` of the servo valve [s] (``z_sv`` of ``base``).
    period : float
        Control period = plant step [s].
    base : PlantParams, optional
        Physics the seed plant is built on (default: the reference plant).

    """
    base = PlantParams() if base is None else base
    if not (b > 0.0 and math.isfinite(b)):
        raise ParameterError(f"parameter 'b' = {b!r} is out of range: allowed 0 < value")
    if not VALVE_LAG_MIN * (1 - 1e-9) <= valve_lag <= VALVE_LAG_MAX * (1 + 1e-9):
        raise ParameterError(f"parameter 'valve_lag' = {valve_lag!r} is out of range: "
                             f'allowed {VALVE_LAG_MIN:g} <= value <= {VALVE_LAG_MAX:g}')
    hyd = base.hydraulics
    # keep K_q (so b) when P_s changes: K_q ~ Q_n sqrt(P_s / dp_n)
    q_n = hyd.rated_flow * math.sqrt(hyd.supply_pressure / SEED_SUPPLY_PRESSURE)
    lin = update(base, {'hydraulics.supply_pressure': SEED_SUPPLY_PRESSURE,
                        'hydraulics.rated_flow': q_n, 'hydraulics.amplifier_gain': 1.0})
    b_per_ka = linearize(lin.hydraulics).b
    substeps = max(1, int(round(period / _INNER_STEP)))
    return update(lin, {
        'hydraulics.amplifier_gain': b / b_per_ka,
        'hydraulics.valve_natural_frequency': 2.0 * hyd.valve_damping / valve_lag,
        'integrator.step': float(period),
        'integrator.substeps': substeps,
    })


def seed_residuals(rows: Any, family: Any) -> Any:
    """
    Return ``(amplitude residuals, phase residuals)`` of sweep rows against Table 4.

    ``rows`` are :class:`~ehservo_ros.core.sweep.SweepRow` at :data:`SEED_FREQUENCIES`;
    residual = ours - seed (points of %, deg). A NaN metric stays NaN.
    """
    amp, ph = [], []
    for row in rows:
        a, p = SEED_TABLE4[float(row.frequency_hz)][family]
        amp.append(row.amplitude_error_pct - a)
        ph.append(row.phase_error_deg - p)
    return np.array(amp), np.array(ph)


@dataclass(frozen=True)
class CalibrationFit:
    """The least-squares fit at one control period."""

    period: float
    b: float
    valve_lag: float
    cost: float
    rows: tuple
    amplitude_residuals: tuple
    phase_residuals: tuple
    evaluations: int

    @property
    def valve_natural_frequency(self) -> float:
        """Fitted ``w_sv`` [rad/s] (``z_sv`` = 0.7)."""
        return 2.0 * 0.7 / self.valve_lag

    def as_dict(self) -> Dict[str, Any]:
        """Return the JSON form."""
        return {'period_s': self.period, 'b': self.b, 'valve_lag_s': self.valve_lag,
                'valve_natural_frequency': self.valve_natural_frequency,
                'cost': self.cost, 'evaluations': self.evaluations,
                'rows': [r.as_dict() for r in self.rows],
                'amplitude_residuals_pct': list(self.amplitude_residuals),
                'phase_residuals_deg': list(self.phase_residuals)}


@dataclass(frozen=True)
class Calibration:
    """Every period's fit, the best one, and the SMC validation on the best plant."""

    fits: tuple
    best: CalibrationFit
    plant: PlantParams
    validation: dict = field(default_factory=dict)
    readings: dict = field(default_factory=dict)
    bounds: tuple = ()

    def as_dict(self) -> Dict[str, Any]:
        """Return the JSON form (keys: best, fits, validation, readings, linear_bounds)."""
        return {'best': self.best.as_dict(), 'fits': [f.as_dict() for f in self.fits],
                'validation': {k: [r.as_dict() for r in rows]
                               for k, rows in self.validation.items()},
                'readings': {k: {'cost': cost, 'rows': [r.as_dict() for r in rows]}
                             for k, (rows, cost) in self.readings.items()},
                'linear_bounds': [b.__dict__ for b in self.bounds]}


def _sweep(plant, controllers, config=None):
    from .sweep import sine_sweep
    return sine_sweep(controllers, SEED_FREQUENCIES, plant_params=plant, config=config)


def _fit_period(period, *, config, x0, base, max_nfev):
    from scipy.optimize import least_squares
    from .sweep import config_for
    cfg = config_for('pid', config)
    cache = {}

    def rows_at(x):
        key = tuple(np.round(x, 12))
        if key not in cache:
            plant = seed_plant(math.exp(x[0]), math.exp(x[1]), period, base=base)
            cache[key] = tuple(_sweep(plant, [cfg])['pid'])
        return cache[key]

    def fun(x):
        amp, ph = seed_residuals(rows_at(x), 'PID')
        # a limit cycle (NaN metric) is as far from the seed as the sweep can tell
        res = np.concatenate([amp / 1.5, ph / 1.0])
        return np.where(np.isfinite(res), res, 1e3)

    lo = [math.log(100.0), math.log(VALVE_LAG_MIN)]
    hi = [math.log(1.0e5), math.log(VALVE_LAG_MAX)]
    x_start = np.clip(np.log(x0), lo, hi)
    sol = least_squares(fun, x_start, bounds=(lo, hi), diff_step=1e-3, x_scale=1.0,
                        max_nfev=max_nfev, xtol=1e-6, ftol=1e-8)
    rows = rows_at(sol.x)
    amp, ph = seed_residuals(rows, 'PID')
    return CalibrationFit(period=float(period), b=float(math.exp(sol.x[0])),
                          valve_lag=float(math.exp(sol.x[1])), cost=float(sol.cost),
                          rows=rows, amplitude_residuals=tuple(map(float, amp)),
                          phase_residuals=tuple(map(float, ph)), evaluations=len(cache))


def calibrate_seed(*, periods: Any = PERIODS, config: Any = None, b0: float = 1.38e3,
                   valve_lag0: float = 2.0e-4, base: Any = None, max_nfev: int = 40,
                   validate: Any = ('smc_paper',), readings: bool = True) -> Any:
    """
    Identify the seed plant's ``b``, valve lag and period from the seed's Table 4 PID row.

    Parameters
    ----------
    periods : sequence of float
        Control periods tried [s]; each gets its own fit of ``(b, valve_lag)``.
    config : ControllerConfig, optional
        Controller configuration (the ``pid`` group holds the seed's printed gains).
    b0, valve_lag0 : float
        Start of the fit (deterministic: the same start gives the same result).
    base : PlantParams, optional
        Physics the seed plant is built on (default: the reference plant).
    max_nfev : int
        Largest number of residual evaluations per period.
    validate : sequence of str
        Controllers run on the best plant against the seed's SMC row (not fitted).
    readings : bool
        Also run every reading of :data:`SMC_READINGS` on the best plant and compute the
        linear bounds (:func:`linear_smc_bound`, with and without a free gain ratio).

    Returns
    -------
    Calibration

    """
    if not periods:
        raise ParameterError("parameter 'periods' is empty: allowed one or more periods")
    fits = tuple(_fit_period(float(T), config=config, x0=(b0, valve_lag0), base=base,
                             max_nfev=max_nfev) for T in periods)
    best = min(fits, key=lambda f: f.cost)
    plant = seed_plant(best.b, best.valve_lag, best.period, base=base)
    validation = _sweep(plant, list(validate), config) if validate else {}
    return Calibration(fits=fits, best=best, plant=plant,
                       validation={k: tuple(v) for k, v in validation.items()},
                       readings=smc_readings(plant, config) if readings else {},
                       bounds=(linear_smc_bound(), linear_smc_bound(free_gain=True))
                       if readings else ())


# readings of the seed's SMC (sec. 7 of shared/reference-plant.md), as smc_paper overrides
SMC_READINGS: Dict[str, Dict[str, Any]] = {
    "as printed (x1, sgn, alpha 1.1, ff at r')": {},
    'e in the variable-speed term': {'smc_paper.switching_state': 'error'},
    'friction ff at the measured speed': {'friction_ff.speed_source': 'measured'},
    'friction ff without its rate term': {'friction_ff.rate_term': False},
    'no friction ff': {'smc_paper.friction_feedforward': False},
    'x3 without the friction model': {'estimator.friction_model': False},
    'boundary layer sat(s/1)': {'smc_paper.switching': 'saturation'},
    'alpha = 0.9 (eq. 26)': {'smc_paper.alpha': 0.9},
}


def smc_readings(plant: Any, config: Any = None, readings: Any = None) -> Any:
    """
    Run ``smc_paper`` under every reading of :data:`SMC_READINGS` on ``plant``.

    Returns
    -------
    dict
        ``{reading: (rows, cost)}``; cost = half the sum of squared residuals against the
        seed's SMC row, amplitude in units of 1.5 points, phase in deg (as the PID fit).

    """
    from .sweep import config_for
    out = {}
    for name, overrides in (SMC_READINGS if readings is None else readings).items():
        rows = tuple(_sweep(plant, [config_for('smc_paper', config, **overrides)])
                     ['smc_paper'])
        amp, ph = seed_residuals(rows, 'SMC')
        res = np.concatenate([amp / 1.5, ph])
        out[name] = (rows, float(0.5 * np.sum(np.where(np.isfinite(res), res, 1e3) ** 2)))
    return out


@dataclass(frozen=True)
class LinearBound:
    """The best the seed's SMC row can be fitted by the linear loop of :func:`linear_smc_bound`."""

    valve_lag: float
    delay: float
    reach_gain: float
    gain_ratio: float
    amplitude_error_pct: tuple
    phase_error_deg: tuple
    cost: float


def _smc_loop(freqs, lag, delay, reach, ratio, wh2, two_xi_wh, c1=80.0, c2=60.0):
    """
    Return the closed-loop response y/r of seed eq. 31 on seed eq. 27 (linear, continuous).

    The plant is ``ratio b V(s) e^(-s delay) / (s (s^2 + 2 xi w s + w^2))`` with a
    second-order valve ``V`` of lag ``2 z / w_v`` (z = 0.7); the controller's model is exact
    when ``ratio = 1`` and its reaching term ``k1 |s|^alpha sgn(s)`` is linearised to
    ``reach * s``. With ``V = 1``, no delay and ``ratio = 1`` the response is exactly 1.
    """
    s = 2j * np.pi * np.asarray(freqs, dtype=float)
    v = 1.0
    if lag > 0.0:
        wv = 1.4 / lag
        v = wv * wv / (s * s + 1.4 * wv * s + wv * wv)
    p = ratio * v * np.exp(-s * delay) / (s * (s * s + two_xi_wh * s + wh2))
    n = c1 * s + c2 * s * s + reach * (c1 + c2 * s + s * s)
    return p * (n + s ** 3) / (1.0 + p * (n - wh2 * s - two_xi_wh * s * s))


def linear_smc_bound(*, free_gain: bool = False, wh2: float = 5852.0,
                     two_xi_wh: float = 30.0) -> Any:
    """
    Fit the seed's SMC row with the most favourable linear reading of its loop.

    Unknowns, all free and bounded: valve lag 0-10 ms, pure delay 0-10 ms (sampling, ZOH),
    linearised reaching gain 0-1e4 1/s, and with ``free_gain`` the ratio of the plant's b to
    the controller's (0.01-100). Friction is left out: the friction feed-forward is meant to
    cancel it. The cost is that of the PID fit (amplitude / 1.5 points, phase in deg), so
    the two are comparable: no plant of this family fits the SMC row better than this.

    Returns
    -------
    LinearBound

    """
    from scipy.optimize import least_squares
    freqs = np.array(SEED_FREQUENCIES)
    seed = np.array([SEED_TABLE4[f]['SMC'] for f in SEED_FREQUENCIES])

    def metrics(x):
        ratio = x[3] if free_gain else 1.0
        t = _smc_loop(freqs, x[0], x[1], x[2], ratio, wh2, two_xi_wh)
        return 100.0 * (np.abs(t) - 1.0), np.degrees(np.angle(t))

    def fun(x):
        a, p = metrics(x)
        return np.concatenate([(a - seed[:, 0]) / 1.5, p - seed[:, 1]])

    x0 = [3e-4, 1e-4, 30.0, 1.0]
    lo, hi = [0.0, 0.0, 0.0, 0.01], [1e-2, 1e-2, 1e4, 100.0]
    if not free_gain:
        x0, lo, hi = x0[:3], lo[:3], hi[:3]
    best: Any = None
    # a few deterministic starts: the fit is not convex in the delay
    for delay0 in (0.0, 1e-4, 1e-3, 3e-3):
        start = list(x0)
        start[1] = delay0
        sol = least_squares(fun, start, bounds=(lo, hi))
        if best is None or sol.cost < best.cost:
            best = sol
    a, p = metrics(best.x)
    return LinearBound(valve_lag=float(best.x[0]), delay=float(best.x[1]),
                       reach_gain=float(best.x[2]),
                       gain_ratio=float(best.x[3]) if free_gain else 1.0,
                       amplitude_error_pct=tuple(map(float, a)),
                       phase_error_deg=tuple(map(float, p)), cost=float(best.cost))
