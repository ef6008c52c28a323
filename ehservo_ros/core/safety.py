"""
Safety logic of the axis: command watchdog, trips and the latched fault state.

What a servo drive does, as plain state machines the nodes call once per step:

* :class:`CommandWatchdog`: no valid command for ``timeout_steps`` plant steps drives the
  valve to null, as a spring-centred spool does on signal loss (CiA 402 / ros2_control
  command time-out). Not latched: a valid command resumes normal operation.
* :class:`TripMonitor`: following-error window with a time-out (CiA 402), over-speed,
  load pressure beyond the cross-port relief's cracking pressure (:func:`pressure_limit`),
  and a non-finite or diverging plant state. A trip puts the axis into a named, latched
  :class:`Fault`; only :meth:`TripMonitor.reset` clears it.

No ROS here: the nodes own the clocks, topics, services and diagnostics.
"""

from dataclasses import dataclass
import math
from typing import Any, Optional

from .paramspec import param, ParameterError

__all__ = [
    'SafetyParams',
    'Fault',
    'FAULT_KINDS',
    'pressure_limit',
    'CommandWatchdog',
    'TripMonitor',
]

FAULT_KINDS = ('following_error', 'overspeed', 'overpressure', 'non_finite_state',
               'diverging_state')


@dataclass(frozen=True)
class SafetyParams:
    """Limits of the watchdog and the trips (defaults sized for the reference plant)."""

    cmd_timeout_steps: int = param(
        20, 'plant steps without a valid command before the valve goes to null', 'steps',
        low=1, high=1000000)
    following_error_window: float = param(
        0.0873, 'following-error window |r - theta| (0.0873 rad = 5 deg); 0 disables',
        'rad', low=0.0, high=1e3)
    following_error_timeout: float = param(
        0.1, 'time the following error may stay outside its window before a trip', 's',
        low=0.0, high=1e3)
    max_speed: float = param(
        20.0, 'over-speed trip |omega| (no-load valve limit of the reference plant: 23 rad/s)',
        'rad/s', low=0.0, high=1e4, low_open=True)
    max_pressure: float = param(
        0.0, "load pressure trip |p_L|; 0: the plant's cross-port relief cracking pressure "
        '(its supply pressure when it has no relief valves)', 'Pa', low=0.0, high=1e10)
    divergence_speed: float = param(
        1.0e3, 'a speed beyond this is a diverging simulation, not a physical over-speed',
        'rad/s', low=0.0, high=1e9, low_open=True)

    def check(self, prefix: str = '') -> None:
        """Refuse limits that contradict each other."""
        if self.divergence_speed < self.max_speed:
            raise ParameterError(
                f'parameter {prefix + "divergence_speed"!r} = {self.divergence_speed!r} must '
                f'be >= {prefix}max_speed = {self.max_speed!r}')


def pressure_limit(params: Any, hydraulics: Any = None) -> float:
    """
    Return the over-pressure trip level [Pa] of ``params`` for a plant's ``hydraulics``.

    An explicit ``max_pressure`` wins. Otherwise the trip follows the rig's physics: the
    valve alone cannot raise ``|p_L|`` beyond the supply pressure, only the shaft pumping
    against a closing spool can, and the cross-port relief valves open at
    ``relief_pressure`` to protect the motor; the trip fires where they open (the
    hydraulics had to protect itself), or at the supply pressure of a plant without them.

    Parameters
    ----------
    params : SafetyParams
        The limits.
    hydraulics : HydraulicParams, optional
        The plant's hydraulics (``core.plant_params``); None: the reference plant's.

    """
    if params.max_pressure > 0.0:
        return params.max_pressure
    if hydraulics is None:
        from .plant_params import HydraulicParams
        hydraulics = HydraulicParams()
    if hydraulics.relief_pressure > 0.0:
        return hydraulics.relief_pressure
    return hydraulics.supply_pressure


@dataclass(frozen=True)
class Fault:
    """
    A latched trip.

    Attributes
    ----------
    kind : str
        One of :data:`FAULT_KINDS`.
    time : float
        Time of the trip [s] (plant or controller time).
    message : str
        What was seen, with the value and the limit.

    """

    kind: str
    time: float
    message: str


class CommandWatchdog:
    """
    Count plant steps since the last valid command.

    Parameters
    ----------
    timeout_steps : int
        Steps without a valid command after which :attr:`expired` is true.

    """

    def __init__(self, timeout_steps: int):
        self.timeout_steps = int(timeout_steps)
        self.steps_since_command = 0
        self.expirations = 0
        self._expired = False

    @property
    def expired(self) -> bool:
        """Whether the valve must be held at null now."""
        return self._expired

    def feed(self) -> bool:
        """Record a valid command for the current step; return True if this ends a time-out."""
        resumed = self._expired
        self.steps_since_command = 0
        self._expired = False
        return resumed

    def expire(self) -> bool:
        """
        Force the time-out now; return True if it starts at this call.

        For a caller that knows the commands are gone without counting steps (lockstep: no
        command for a wall-clock grace period, so no step was taken to count).
        """
        if self._expired:
            return False
        self._expired = True
        self.expirations += 1
        return True

    def tick(self) -> bool:
        """Advance one plant step; return True when the time-out starts at this step."""
        self.steps_since_command += 1
        if not self._expired and self.steps_since_command >= self.timeout_steps:
            self._expired = True
            self.expirations += 1
            return True
        return False


class TripMonitor:
    """
    Check every step for trips and latch the first one.

    Parameters
    ----------
    params : SafetyParams
        The limits.
    hydraulics : HydraulicParams, optional
        The plant's hydraulics, for the over-pressure level (:func:`pressure_limit`); the
        plant node sets :attr:`hydraulics` again when its parameters change.

    """

    def __init__(self, params: SafetyParams, *, hydraulics: Any = None):
        self.params = params
        self.hydraulics = hydraulics
        self.fault: Optional[Fault] = None
        self._outside_since: Optional[float] = None

    @property
    def tripped(self) -> bool:
        """Whether a fault is latched."""
        return self.fault is not None

    def reset(self) -> None:
        """Clear the latched fault (the caller decides whether it is safe to)."""
        self.fault = None
        self._outside_since = None

    def _trip(self, kind, t, message):
        if self.fault is None:
            self.fault = Fault(kind, float(t), message)
        return self.fault

    def check_state(self, t: float, omega: float, p_load: float,
                    *others: float) -> Optional[Fault]:
        """
        Check the plant's state; return the latched :class:`Fault` or None.

        Parameters
        ----------
        t : float
            Time [s].
        omega : float
            Shaft speed [rad/s].
        p_load : float
            Load pressure [Pa].
        *others : float
            Further state components that must be finite (angle, spool).

        """
        if self.fault is not None:
            return self.fault
        p = self.params
        values = (omega, p_load) + others
        if not all(math.isfinite(v) for v in values):
            return self._trip('non_finite_state', t,
                              f'non-finite plant state {tuple(float(v) for v in values)}')
        if abs(omega) > p.divergence_speed:
            return self._trip('diverging_state', t,
                              f'speed {omega:.6g} rad/s beyond {p.divergence_speed:g} rad/s')
        if abs(omega) > p.max_speed:
            return self._trip('overspeed', t,
                              f'speed {omega:.6g} rad/s beyond max_speed {p.max_speed:g} rad/s')
        limit = pressure_limit(p, self.hydraulics)
        if abs(p_load) > limit:
            what = 'max_pressure' if p.max_pressure > 0.0 else 'the relief setting'
            return self._trip('overpressure', t,
                              f'load pressure {p_load:.6g} Pa beyond {what} {limit:g} Pa')
        return None

    def check_following(self, t: float, error: float) -> Optional[Fault]:
        """
        Check the following error ``r - theta`` [rad]; return the latched fault or None.

        A trip needs the error outside the window continuously for longer than the time-out.
        """
        if self.fault is not None:
            return self.fault
        p = self.params
        if p.following_error_window <= 0.0:
            return None
        if not math.isfinite(error) or abs(error) > p.following_error_window:
            if self._outside_since is None:
                self._outside_since = t
            if t - self._outside_since >= p.following_error_timeout:
                return self._trip('following_error', t,
                                  f'following error {error:.6g} rad outside '
                                  f'+-{p.following_error_window:g} rad for '
                                  f'{t - self._outside_since:.3g} s')
        else:
            self._outside_since = None
        return None
