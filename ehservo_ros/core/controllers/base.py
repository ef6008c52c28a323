"""The interface every controller of the core honours."""

from typing import Any, Protocol

__all__ = ['Controller']


class Controller(Protocol):
    """
    A discrete-time controller run at a fixed period.

    It sees only what a real rig measures (a
    :class:`~ehservo_ros.core.plant.Measurement`: angle, speed, hydraulic torque) and the
    :class:`~ehservo_ros.core.reference.Reference`; it returns the valve command [V],
    saturated at the command limit. Works on scalars, or on arrays of N plants when the
    controller was built for a batch.
    """

    def reset(self) -> None:
        """Forget all internal state (integrators, filters, estimates)."""

    def update(self, t: Any, meas: Any, ref: Any) -> Any:
        """Return the valve command [V] for time ``t`` [s]."""
