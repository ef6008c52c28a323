"""
The continuous (Makkar) friction model of the seed paper.

The model takes the shaft speed in **deg/s**, as the seed does (eq. 8, Table 1); everything
else in the project is SI, so the conversion from rad/s happens here, at the edge, once.
The seed's eq. 14 prints ``tan`` in the Coulomb term; eq. 8 and Table 1 make clear it is
``tanh``, which is what is implemented.
"""

from dataclasses import dataclass
import math
from typing import Any

import numpy as np

from .paramspec import param

__all__ = [
    'FrictionParams',
    'RAD_TO_DEG',
    'friction_torque',
    'friction_torque_deg',
    'friction_slope',
]

RAD_TO_DEG = 180.0 / math.pi


@dataclass(frozen=True)
class FrictionParams:
    """
    Parameters k1..k6 of the continuous friction model (seed eq. 8, Table 1).

    ``k2``, ``k3`` and ``k5`` multiply the speed in deg/s; ``k1``, ``k4`` are N*m and ``k6``
    is N*m per deg/s.
    """

    k1: float = param(24.26, 'Stribeck amplitude k1 of seed eq. 8', 'N*m',
                      low=-1e4, high=1e4)
    k2: float = param(-12.77, 'Stribeck rate k2 of seed eq. 8 (per deg/s)', 's/deg',
                      low=-1e5, high=1e5)
    k3: float = param(-468.3, 'Stribeck rate k3 of seed eq. 8 (per deg/s)', 's/deg',
                      low=-1e5, high=1e5)
    k4: float = param(24.55, 'Coulomb amplitude k4 of seed eq. 8', 'N*m',
                      low=-1e4, high=1e4)
    k5: float = param(12.34, 'Coulomb rate k5 of seed eq. 8 (per deg/s)', 's/deg',
                      low=-1e5, high=1e5)
    k6: float = param(0.3057, 'viscous coefficient k6 of seed eq. 8', 'N*m*s/deg',
                      low=-1e4, high=1e4)

    def as_array(self) -> np.ndarray:
        """Return ``[k1, ..., k6]`` as a float array."""
        return np.array([self.k1, self.k2, self.k3, self.k4, self.k5, self.k6])


def friction_torque_deg(qd_deg: Any, k1: float, k2: float, k3: float, k4: float, k5: float,
                        k6: float) -> Any:
    """
    Friction torque [N*m] at speed ``qd_deg`` [deg/s]; seed eq. 8.

    Works on floats and on numpy arrays (broadcasting over speed and parameters).
    """
    tanh = np.tanh if isinstance(qd_deg, np.ndarray) or isinstance(k1, np.ndarray) \
        else math.tanh
    # seed eq. 8
    return (k1 * (tanh(k2 * qd_deg) - tanh(k3 * qd_deg))
            + k4 * tanh(k5 * qd_deg) + k6 * qd_deg)


def friction_torque(omega: Any, fp: 'FrictionParams' = FrictionParams()) -> Any:
    """Friction torque [N*m] at shaft speed ``omega`` [rad/s] (seed eq. 8 in deg/s)."""
    return friction_torque_deg(omega * RAD_TO_DEG, fp.k1, fp.k2, fp.k3, fp.k4, fp.k5, fp.k6)


def friction_slope(omega: Any, fp: 'FrictionParams' = FrictionParams()) -> Any:
    """Return the slope dT_f/domega [N*m*s/rad] of seed eq. 8 at ``omega`` [rad/s]."""
    q = omega * RAD_TO_DEG
    tanh = np.tanh if isinstance(q, np.ndarray) else math.tanh

    def sech2(x):
        # 1 - tanh^2 rather than 1/cosh^2: cosh overflows at the speeds k3 multiplies
        return 1.0 - tanh(x) ** 2

    d = (fp.k1 * (fp.k2 * sech2(fp.k2 * q) - fp.k3 * sech2(fp.k3 * q))
         + fp.k4 * fp.k5 * sech2(fp.k5 * q) + fp.k6)
    return d * RAD_TO_DEG
