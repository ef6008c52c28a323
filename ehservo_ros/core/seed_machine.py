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


def seed_plant(b, valve_lag, period, *, base=None):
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


def seed_residuals(rows, family):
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
    def valve_natural_frequency(self):
        """Fitted ``w_sv`` [rad/s] (``z_sv`` = 0.7)."""
        return 2.0 * 0.7 / self.valve_lag

    def as_dict(self):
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

    def as_dict(self):
        """Return the JSON form (keys: best, fits, validation)."""
        return {'best': self.best.as_dict(), 'fits': [f.as_dict() for f in self.fits],
                'validation': {k: [r.as_dict() for r in rows]
                               for k, rows in self.validation.items()}}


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


def calibrate_seed(*, periods=PERIODS, config=None, b0=1.38e3, valve_lag0=2.0e-4,
                   base=None, max_nfev=40, validate=('smc_paper',)):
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
                       validation={k: tuple(v) for k, v in validation.items()})
