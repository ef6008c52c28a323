"""
The reference governor of real time: a setpoint move re-planned from where a stalled axis is.

On an ordinary Linux the loop can stall: the controller or the plant is not scheduled for
tens or hundreds of milliseconds, the plant's watchdog nulls the valve and the axis stops,
while the shaped reference moves on with the wall clock. After the stall the axis is behind
by the stall times the move's speed (0.2 s at 1 rad/s: 0.2 rad), more than the
following-error window (0.087 rad), and the controller's feedback, slowed for real time
(docs/realtime.md), cannot catch up within the trip's time-out: ``following_error`` trips
although nothing is unstable (issue 14: 3 of 14 setpoint runs beside a busy process,
2026-12-23).

The governor asks the reference's source to re-plan the move from the axis instead: when the
following error ``r - theta`` leaves ``window``, the controller sends the axis state
(docs/interface.md, "Reference re-plan") and the command node's setpoint shaper restarts
from it toward the same target (:meth:`~ehservo_ros.core.signals.SetpointShaper.resync`).
The move then ends later by about the stall, inside the shaper's limits, and the error is
back near zero. A machine tool's "following error re-sync" does the same.

Safety: a re-plan moves the reference to the axis, so it could hide a jammed or runaway axis
from the following-error trip. At most one re-plan is asked per ``holdoff``: a jam lets the
re-planned reference leave the axis again and the trip fires before the next re-plan may
(with the shipped limits and trip, an axis jammed at the start of a 0.5 rad move: re-plan
at 0.064 s, trip at 0.287 s, 0.22 s later against the holdoff 0.5 s; without the governor
the trip comes at 0.212 s; ``test/test_governor.py::test_a_jammed_axis_still_trips_despite_
re_plans``). A
runaway is also caught by the plant's over-speed trip. Signals (a sine) are not re-planned:
the command node counts the request and the trip stays the rule.
"""

from dataclasses import dataclass
import math
from typing import Optional, Sequence

from .paramspec import param, validate
from .reference import Reference
from .signals import check_schedule, SetpointShaper, ShaperParams

__all__ = ['GovernorParams', 'ReferenceGovernor', 'GovernedSetpoints']


@dataclass(frozen=True)
class GovernorParams:
    """The reference governor (``node.governor.*`` of the controller, real time only)."""

    window: float = param(0.03, 'real time: a following error |r - theta| beyond this asks '
                          'the command node to re-plan its setpoint move from the axis '
                          '(0: never; below the following-error window)', 'rad', low=0.0,
                          high=10.0)
    holdoff: float = param(0.5, 'real time: least time between two re-plans (a jammed or '
                           'runaway axis still trips following_error)', 's', low=0.0,
                           high=3600.0, low_open=True)
    topic: str = param('/reference_replan', 'topic of the re-plan requests '
                       '(sensor_msgs/JointState: the axis position and speed)')


class ReferenceGovernor:
    """
    Decide when the reference should be re-planned from the axis (see the module docstring).

    Parameters
    ----------
    params : GovernorParams
        Window and holdoff.

    """

    def __init__(self, params: GovernorParams):
        self.params = params
        self.count = 0
        self._last: Optional[float] = None

    def reset(self) -> None:
        """Forget the last re-plan (a reset of the loop)."""
        self._last = None

    def due(self, t: float, error: float) -> bool:
        """
        Return whether a re-plan is asked at time ``t`` [s] for the following error [rad].

        True when the window is enabled, ``|error|`` is beyond it (finite: a non-finite
        error is the trip's, never a re-plan) and no re-plan was asked in the last
        ``holdoff`` seconds; the request is then counted.
        """
        p = self.params
        if p.window <= 0.0 or not math.isfinite(error) or abs(error) <= p.window:
            return False
        if self._last is not None and t - self._last < p.holdoff:
            return False
        self._last = t
        self.count += 1
        return True


class GovernedSetpoints:
    """
    A setpoint sequence that the governor can re-plan: the offline form of the command node.

    As :class:`~ehservo_ros.core.signals.ShapedSetpoints` (target ``targets[i]`` set at
    ``times[i]``, the reference of step k the shaper's k-th step), but computed as it is
    asked for, so that :meth:`resync` can restart the move from the axis at a step (the
    offline closed loop's ``governor=``). ``evaluate`` takes one time; a time beyond the
    steps computed so far computes the steps up to it (a horizon's look ahead), which a
    re-plan before them replaces, as the command node's next batch replaces its prediction.

    Parameters
    ----------
    targets, times : sequence of float
        Target angles [rad] and the times they are set [s] (ascending).
    params : ShaperParams, optional
        Limits and period (default: those of config/command.yaml).
    initial : float
        Angle at rest at t = 0 [rad].

    """

    name = 'governed_setpoints'

    def __init__(self, targets: Sequence[float], times: Sequence[float], *,
                 params: Optional[ShaperParams] = None, initial: float = 0.0) -> None:
        params = ShaperParams() if params is None else validate(params)
        check_schedule(targets, times)
        self.dt = params.dt
        self.targets, self.times = list(targets), list(times)
        self.initial = initial
        self.shaper = SetpointShaper.from_params(params)
        self.reset()

    def reset(self) -> None:
        """Forget every step computed and re-plan: the sequence starts again."""
        self.shaper.reset(self.initial)
        self.refs: list = []
        self.replans = 0

    def _extend(self, k: int) -> None:
        while len(self.refs) <= k:
            n = len(self.refs)
            target = None
            for tt, target_i in zip(self.times, self.targets):
                if tt <= n * self.dt + 1e-12:
                    target = target_i
            if target is not None and target != self.shaper.target:
                self.shaper.set_target(target)
            self.refs.append(self.shaper.step())

    def evaluate(self, t: float) -> Reference:
        """Return the :class:`Reference` of the step at ``t`` [s] (one time, t >= 0)."""
        k = max(0, int(round(float(t) / self.dt)))
        self._extend(k)
        return self.refs[k]

    def resync(self, k: int, angle: float, speed: float) -> None:
        """Restart the move from ``angle``, ``speed`` at the end of step ``k - 1``."""
        k = max(1, int(k))
        self._extend(k - 1)
        prev = self.refs[k - 1]
        # the shaper's state after step k - 1, then the axis in place of its position
        self.shaper.p, self.shaper.v, self.shaper.a = prev.r, prev.rd, prev.rdd
        self.shaper.resync(angle, speed)
        del self.refs[k:]
        self.replans += 1
