"""
The plant station: the simulated plant with its safety, as a plant node (or a harness) owns it.

:class:`PlantStation` holds the :class:`~ehservo_ros.core.plant.PlantSimulator`, the command
watchdog, the trip monitor, the input counters, the held command and the step count. It knows
nothing of messages or time modes; ``plant_node`` (through
:class:`~ehservo_ros.core.lockstep.LockstepProtocol` in lockstep, its own timer in real time)
decides when a command is taken and when the plant steps.

The step/command interface, in the order a caller uses it:

1. :meth:`PlantStation.take` judges one incoming command (validated against the command
   limit, counted by reason, the watchdog fed when it is usable) and returns the
   :class:`~ehservo_ros.core.validation.Verdict`; the held command does not change.
2. :meth:`PlantStation.hold` makes a value the held command (the caller decides which
   command answers the current step: the first one in lockstep, the newest in real time).
3. :meth:`PlantStation.advance` steps the plant one control period with the applied command
   (:meth:`applied`: null while a trip is latched or the watchdog has expired) and runs the
   checks: the watchdog counts the step, the trips are checked on the new state, and a
   non-finite or diverging state restarts the plant from rest at the same time.

A rule about which command may answer a step belongs between 1 and 2; it needs no change of
:meth:`advance`. The late-command rule of real time (issue 14,
:class:`~ehservo_ros.core.timing.MissingCommandRule`, docs/realtime.md) is one: the caller
numbers the states it publishes (:meth:`published`), says which state each accepted command
answers (:meth:`answered`), passes on the controller's horizons (:meth:`set_horizon`), and
at a tick where the answer to the newest state has not come calls :meth:`late` before
:meth:`advance`. Lockstep never calls them: its steps are unchanged.
"""

from __future__ import annotations

from collections import deque
import math
from typing import Callable, Deque, Dict, Optional, Sequence

from ehservo_ros.core.plant import Measurement, PlantSimulator
from ehservo_ros.core.plant_model import OMEGA, P_L, THETA, XV
from ehservo_ros.core.plant_params import PlantParams
from ehservo_ros.core.safety import CommandWatchdog, Fault, SafetyParams, TripMonitor
from ehservo_ros.core.timing import MissingCommandRule
from ehservo_ros.core.validation import check_command, check_commands, InputCounters, Verdict

__all__ = ['Log', 'PlantStation', 'quiet', 'stop_step']

#: ``log(level, text, throttle=0.0)``: ``level`` one of ``'info'``, ``'warning'``, ``'error'``;
#: ``throttle`` > 0 [s]: a message of a flood, said at most once that often
Log = Callable[..., None]


def quiet(level: str, text: str, throttle: float = 0.0) -> None:
    """Log nothing (the default :data:`Log`)."""


def stop_step(stop_time: float, dt: float) -> Optional[int]:
    """Return the step at which a run of ``stop_time`` [s] stops; None when 0 (forever)."""
    return int(round(stop_time / dt)) if stop_time > 0.0 else None


class PlantStation:
    """
    The simulated plant with its watchdog, trips and step count (see the module docstring).

    Parameters
    ----------
    params : PlantParams
        The plant; its ``integrator.step`` is the control period.
    safety : SafetyParams
        Watchdog time-out and trip limits.
    log : callable, optional
        ``log(level, text)`` for the watchdog and trip messages.
    missing_command : {'last', 'horizon', 'null'}
        Real time: the command over a period whose answer is late
        (:class:`~ehservo_ros.core.timing.MissingCommandRule`).
    feedback : float
        The rule's decay of the held feedback per late period.

    Attributes
    ----------
    sim : PlantSimulator
        The physics.
    k : int
        Steps taken.
    u : float
        The held command [V].
    watchdog : CommandWatchdog
    trips : TripMonitor
    inputs : InputCounters
        Every command taken, counted by verdict reason.
    rule : MissingCommandRule
        Real time: the late-command rule over the answered commands and the horizons.
    late_periods : int
        Periods stepped with the rule's command (:meth:`late`, ``hold`` not ``'last'``).
    horizons_received, horizons_rejected : int
        Horizons taken by :meth:`set_horizon`, and refused (for a state not published).

    """

    # states remembered for matching a horizon's stamp (2 s at 1 kHz)
    STAMPS_KEPT = 2000
    # the most periods one late tick catches up (a stopped process would otherwise come back
    # to minutes of steps in one callback); the caller rebases its clock beyond that
    CATCH_UP_MAX = 1000

    def __init__(self, params: PlantParams, safety: SafetyParams, *, log: Log = quiet,
                 missing_command: str = 'last', feedback: float = 0.5):
        self.params = params
        self.safety = safety
        self.log = log
        self.sim = PlantSimulator(params)
        self.dt = params.integrator.step
        self.k = 0
        self.u = 0.0
        self.watchdog = CommandWatchdog(safety.cmd_timeout_steps)
        # the over-pressure trip follows the plant's relief setting (docs/safety.md)
        self.trips = TripMonitor(safety, hydraulics=params.hydraulics)
        self.inputs = InputCounters()
        self.rule = MissingCommandRule(missing_command, feedback)
        self.late_periods = 0
        self.horizons_received = 0
        self.horizons_rejected = 0
        # stamp [ns] of a published state -> its step (the horizons name their state by it)
        self._steps_of: Dict[int, int] = {}
        # the steps of the recent published states, in order (with catch-up steps between
        # them they are not consecutive)
        self._published: Deque[int] = deque(maxlen=self.STAMPS_KEPT)
        self.caught_up = 0

    # -- parameters ------------------------------------------------------------------------
    def set_params(self, params: PlantParams) -> None:
        """Rebuild the simulator with new plant parameters, keeping its state and time."""
        sim = PlantSimulator(params)
        sim.reset(x0=self.sim.x, t0=self.sim.t)
        self.sim = sim
        self.params = params
        self.trips.hydraulics = params.hydraulics

    def set_safety(self, safety: SafetyParams) -> None:
        """Apply new safety parameters to the watchdog and the trips."""
        self.safety = safety
        self.watchdog.timeout_steps = safety.cmd_timeout_steps
        self.trips.params = safety

    # -- commands ----------------------------------------------------------------------------
    def take(self, value: object) -> Verdict:
        """Judge and count one incoming command; feed the watchdog when it is usable."""
        verdict = self.inputs.add(check_command(
            value, limit=self.params.hydraulics.command_limit))
        if verdict.accepted:
            self.watchdog.feed()
        return verdict

    def hold(self, value: float) -> None:
        """Make ``value`` [V] the command held from the next step on."""
        self.u = value

    def applied(self) -> float:
        """Return the command the valve sees: null while tripped or timed out."""
        if self.trips.tripped or self.watchdog.expired:
            return 0.0
        return self.u

    def reset_fault(self) -> Optional[Fault]:
        """Clear a latched trip; the held command is null until a new one; return the fault."""
        fault = self.trips.fault
        self.trips.reset()
        # never resume with a command from before the trip (nor a horizon predicted then)
        self.u = 0.0
        self.rule.reset()
        return fault

    # -- late commands (real time) -----------------------------------------------------------
    def published(self, stamp_ns: int) -> None:
        """Record that the state of the current step ``k`` went out stamped ``stamp_ns``."""
        self._steps_of[int(stamp_ns)] = self.k
        self._published.append(self.k)
        if len(self._steps_of) > self.STAMPS_KEPT:
            for old in list(self._steps_of)[:self.STAMPS_KEPT // 2]:
                del self._steps_of[old]

    def answered(self, waiting: int, u: float) -> None:
        """
        Take the accepted command ``u`` as the answer to a published state.

        ``waiting`` states are still unanswered after it; they are the newest published,
        so ``u`` answers the one published before them (its step, counting the steps a late
        tick caught up between them: :meth:`catch_up`).
        """
        waiting = int(waiting)
        k = self._published[-1 - waiting] if waiting < len(self._published) \
            else self.k - waiting
        self.rule.command(k, u)

    def set_horizon(self, stamp_ns: Optional[int], ff: Optional[Sequence[float]]) -> bool:
        """
        Take a horizon ``ff`` [V] predicted after the state stamped ``stamp_ns``.

        Returns whether it was taken: refused (and counted) when ``ff`` is None (an invalid
        message; ``stamp_ns`` too when the message was no trajectory at all), names no state
        this station published recently, or holds a value a command would be refused for
        (non-finite, absurd: :func:`check_command`); values beyond the command limit are
        clamped to it, as a command is.
        """
        k = None if stamp_ns is None else self._steps_of.get(int(stamp_ns))
        verdict = None if ff is None else check_commands(
            ff, limit=self.params.hydraulics.command_limit)
        if k is None or verdict is None or not verdict.accepted:
            self.horizons_rejected += 1
            return False
        self.rule.set_horizon(k, verdict.value.tolist())
        self.horizons_received += 1
        return True

    def late(self) -> None:
        """
        Apply the rule: the answer to the state of step ``k`` has not come by the next tick.

        ``'last'`` keeps the held command (the old rule, nothing changes). Otherwise the
        rule's command is held over this period; while a horizon predicts the period it
        counts as a command, so the watchdog counts from the horizon's end.
        """
        if self.rule.hold == 'last':
            return
        if self.rule.covers(self.k):
            self.watchdog.feed()
        self.u = float(self.rule.missing(self.k))
        self.late_periods += 1

    def catch_up(self, due: int) -> int:
        """
        Step the periods a late tick left out, up to step ``due``; return how many.

        Real time: the physics does not wait for a busy loop. A tick that comes more than a
        period late would otherwise step one period for the wall time of several, and the
        simulated plant would run slower than the wall clock that the reference follows
        (20 % slower at normal priority here: a phase lag that is the simulation's, not the
        loop's). Each period caught up has no answer of its own: :meth:`late` (the rule's
        command), then :meth:`advance`. At most :data:`CATCH_UP_MAX` periods per call.
        """
        n = 0
        due = min(int(due), self.k + self.CATCH_UP_MAX)
        while self.k < due:
            self.late()
            self.advance()
            n += 1
        self.caught_up += n
        return n

    def expire(self) -> None:
        """Null the valve now: the commands are known to be gone (lockstep coasting)."""
        self.watchdog.expire()

    # -- stepping ----------------------------------------------------------------------------
    def advance(self) -> None:
        """Step the plant one period with the applied command, then run the checks."""
        if self.watchdog.tick():
            self.log('warning', f'command watchdog: no valid command for '
                     f'{self.watchdog.timeout_steps} steps, valve to null')
        self.sim.step(self.applied())
        self.k += 1
        x = self.sim.x
        before = self.trips.fault
        fault = self.trips.check_state(self.k * self.dt, float(x[OMEGA]), float(x[P_L]),
                                       float(x[THETA]), float(x[XV]))
        if fault is not None and before is None:
            self.log('error', f'trip {fault.kind}: {fault.message}; valve to null '
                     '(latched, call ~/reset_fault)')
        if fault is not None and (not self.finite()
                                  or abs(float(x[OMEGA])) > self.safety.divergence_speed):
            # a non-finite or diverging state means nothing: keep what is published finite
            # by restarting from rest at the same time (every step while it stays so)
            self.sim.reset(t0=self.sim.t)

    def reached(self, stop: Optional[int]) -> bool:
        """Whether step k is at or past step ``stop`` (never when ``stop`` is None)."""
        return stop is not None and self.k >= stop

    def measure(self) -> Measurement:
        """Return the measurement of the current state."""
        return self.sim.measure()

    def finite(self) -> bool:
        """Whether every state variable is finite."""
        return all(math.isfinite(float(v)) for v in self.sim.x.ravel())

    def status(self) -> dict:
        """Return the station's counters for diagnostics (the documented key names)."""
        out = {
            'step': self.k,
            'plant_time_s': self.k * self.dt,
            'finite_state': bool(self.finite()),
            'fault': self.trips.fault.kind if self.trips.fault else 'none',
            # the analysis marks a tripped run with the trip's plant time (issue 13.3)
            'fault_time_s': self.trips.fault.time if self.trips.fault else '',
            'watchdog_expired': self.watchdog.expired,
            'watchdog_expirations': self.watchdog.expirations,
            'steps_since_command': self.watchdog.steps_since_command,
            'late_periods': self.late_periods,
            'caught_up_steps': self.caught_up,
            'horizons_received': self.horizons_received,
            'horizons_rejected': self.horizons_rejected,
        }
        return out

    def input_counts(self) -> dict:
        """Return the command counts by reason as ``input_<reason>`` keys."""
        return {f'input_{key}': value for key, value in self.inputs.counts.items()}
