"""The reference a controller tracks: angle and its first three time derivatives."""

from dataclasses import dataclass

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

    r: object
    rd: object = 0.0
    rdd: object = 0.0
    rddd: object = 0.0
