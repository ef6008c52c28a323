"""Linearisation of the plant around rest (reference sec. 2, seed eq. 27)."""

from dataclasses import dataclass
import math
from typing import Any

__all__ = ['Linearization', 'linearize']


@dataclass(frozen=True)
class Linearization:
    """
    ``theta''' = -wh2 theta' - two_xi_wh theta'' + b u`` (seed eq. 27).

    Attributes
    ----------
    wh2 : float
        Squared hydraulic natural frequency w_h^2 [1/s^2].
    two_xi_wh : float
        2 xi_h w_h [1/s].
    b : float
        Input gain [rad/(s^3 V)].
    kq : float
        Valve flow gain at rest per volt of command [m^3/(s V)].

    """

    wh2: float
    two_xi_wh: float
    b: float
    kq: float

    @property
    def wh(self) -> float:
        """Hydraulic natural frequency [rad/s]."""
        return math.sqrt(self.wh2)

    @property
    def wh_hz(self) -> float:
        """Hydraulic natural frequency [Hz]."""
        return self.wh / (2.0 * math.pi)

    @property
    def xi_h(self) -> float:
        """Hydraulic damping ratio [-]."""
        return self.two_xi_wh / (2.0 * self.wh)

    def f(self, x2: Any, x3: Any) -> Any:
        """Evaluate the seed's model term -wh2 x2 - two_xi_wh x3 (eq. 27)."""
        return -self.wh2 * x2 - self.two_xi_wh * x3


def linearize(hyd: Any) -> 'Linearization':
    """
    Linearise :class:`~ehservo_ros.core.plant_params.HydraulicParams` (reference sec. 2).

    An ideal valve (``xv = i / i_n``) at rest, ``p_L = 0``, gives seed eq. 27.
    """
    c = 4.0 * hyd.bulk_modulus / hyd.oil_volume
    wh2 = c * (hyd.displacement ** 2 + hyd.leakage * hyd.viscous_damping) / hyd.inertia
    two_xi_wh = c * hyd.leakage + hyd.viscous_damping / hyd.inertia
    kq = (hyd.rated_flow * math.sqrt(hyd.supply_pressure / hyd.rated_pressure_drop)
          * hyd.amplifier_gain / hyd.rated_current)
    b = c * hyd.displacement * kq / hyd.inertia
    return Linearization(wh2=wh2, two_xi_wh=two_xi_wh, b=b, kq=kq)
