"""
The actuator's envelope for sine tracking (reference sec. 3).

A shaft sine ``theta = A sin(2 pi f t)`` needs, from the torque balance (seed eq. 3),
``D_m p_L = J_t theta'' + B_m theta' + T_f(theta') + T_L`` and, from the pressure
equation (seed eq. 2), the load flow ``Q = D_m theta' + C_tm p_L + V_t/(4 beta_e) dp_L/dt``.
The valve at full opening delivers at most ``Q_n sqrt((P_s - sign(Q) p_L)/dp_n)``. The
sine is trackable at f when the required flow stays inside that limit over the whole
period; the highest f below which every frequency is trackable is the limit any
controller faces without saturating.

Modelling choice (documented in docs/plant.md): ``dp_L/dt`` carries the inertial and
viscous terms but not the friction's own derivative. The friction flips by about 48 N*m
within microseconds as the speed crosses zero; counted as a flow *rate* it would demand
hundreds of litres per second and declare every frequency infeasible, while the oil
volume it needs (``V_t/(4 beta_e) * 2 T_c / D_m``, about 0.14 mL) is a one-off step the
valve supplies in a fraction of a millisecond. The friction level itself stays in
``p_L``. This reproduces the reference's 22 Hz at 1 deg, 31 Hz at 0.5 deg, 16 Hz at 2 deg.
"""

from dataclasses import dataclass
import math
from typing import Any

import numpy as np

from .friction import friction_torque
from .paramspec import ParameterError

__all__ = ['SineDemand', 'sine_demand', 'sine_trackable', 'frequency_limit']


@dataclass(frozen=True)
class SineDemand:
    """
    What a shaft sine asks of the valve over one period.

    Attributes
    ----------
    margin : float
        ``min (Q_available - |Q_required|) / Q_n`` over the period [-]; >= 0 trackable.
    peak_flow : float
        Largest required flow magnitude [m^3/s].
    peak_pressure : float
        Largest load pressure magnitude [Pa].

    """

    margin: float
    peak_flow: float
    peak_pressure: float

    @property
    def trackable(self) -> bool:
        """Whether the valve's full-opening flow covers the demand all period long."""
        return self.margin >= 0.0


def sine_demand(params: Any, amplitude: float, frequency: float, samples: int = 2048
                ) -> 'SineDemand':
    """
    Return the :class:`SineDemand` of ``theta = amplitude sin(2 pi frequency t)``.

    Parameters
    ----------
    params : PlantParams
        The plant (its constant load torque is included; the sine load is not).
    amplitude : float
        Shaft amplitude [rad], > 0.
    frequency : float
        Sine frequency [Hz], > 0.
    samples : int
        Phase samples per period.

    """
    if not amplitude > 0.0 or not math.isfinite(amplitude):
        raise ParameterError(f'parameter amplitude = {amplitude!r} is out of range: '
                             'allowed finite, 0 < value')
    if not frequency > 0.0 or not math.isfinite(frequency):
        raise ParameterError(f'parameter frequency = {frequency!r} is out of range: '
                             'allowed finite, 0 < value')
    hyd = params.hydraulics
    w = 2.0 * math.pi * frequency
    phase = 2.0 * math.pi * np.arange(samples) / samples
    speed = amplitude * w * np.cos(phase)
    accel = -amplitude * w * w * np.sin(phase)
    jerk = -amplitude * w ** 3 * np.cos(phase)
    # seed eq. 3 solved for the load pressure
    p_load = (hyd.inertia * accel + hyd.viscous_damping * speed
              + friction_torque(speed, params.friction) + params.load.constant) \
        / hyd.displacement
    dp_load = (hyd.inertia * jerk + hyd.viscous_damping * accel) / hyd.displacement
    # seed eq. 2 solved for the load flow
    flow = (hyd.displacement * speed + hyd.leakage * p_load
            + hyd.oil_volume / (4.0 * hyd.bulk_modulus) * dp_load)
    arg = np.maximum(hyd.supply_pressure - np.sign(flow) * p_load, 0.0)
    available = hyd.rated_flow * np.sqrt(arg / hyd.rated_pressure_drop)
    margin = float(np.min(available - np.abs(flow)) / hyd.rated_flow)
    return SineDemand(margin=margin, peak_flow=float(np.abs(flow).max()),
                      peak_pressure=float(np.abs(p_load).max()))


def sine_trackable(params: Any, amplitude: float, frequency: float) -> bool:
    """Return whether a shaft sine of ``amplitude`` [rad] at ``frequency`` [Hz] fits."""
    return sine_demand(params, amplitude, frequency).trackable


def frequency_limit(params: Any, amplitude: float, *, f_max: float = 1000.0,
                    step: float = 0.25, tol: float = 1e-3) -> float:
    """
    Return the highest frequency [Hz] up to which every sine of ``amplitude`` [rad] fits.

    Scans upward from ``step`` in steps of ``step`` Hz to the first frequency that does not
    fit, then bisects to ``tol`` Hz. Returns ``f_max`` if everything up to it fits and 0.0
    if even ``step`` Hz does not.
    """
    lo = 0.0
    f = step
    while f <= f_max:
        if not sine_trackable(params, amplitude, f):
            break
        lo = f
        f += step
    else:
        return f_max
    hi = f
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if sine_trackable(params, amplitude, mid):
            lo = mid
        else:
            hi = mid
    return lo
