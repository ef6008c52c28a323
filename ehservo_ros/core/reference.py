"""The reference a controller tracks: angle and its first three time derivatives."""

from dataclasses import dataclass
from typing import Any

__all__ = ['Reference']


@dataclass(frozen=True)
class Reference:
    """
    Reference angle and derivatives at one instant (floats) or many (arrays).

    The SMC of the seed (eq. 31) needs ``r'''``; signals provide all four exactly.

    Attributes
    ----------
    r : float or numpy.ndarray
        Angle [rad].
    rd : float or numpy.ndarray
        Speed [rad/s].
    rdd : float or numpy.ndarray
        Acceleration [rad/s^2].
    rddd : float or numpy.ndarray
        Jerk [rad/s^3].

    """

    r: Any
    rd: Any = 0.0
    rdd: Any = 0.0
    rddd: Any = 0.0
