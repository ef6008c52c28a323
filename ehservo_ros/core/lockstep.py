"""
The lockstep protocol of the plant: start gate, one command per state, resend, coast/resync.

:class:`LockstepProtocol` drives a :class:`~ehservo_ros.core.station.PlantStation` from the
events a plant node sees, with every wall-clock decision taken on an injected ``clock``, so
the whole protocol is tested without processes (``test/test_lockstep_protocol.py``):

* **start gate** (:meth:`~LockstepProtocol.poll_gate`): step 0 is published once every
  condition of ``graph()`` holds (``(what, have, need)`` rows: matched subscriptions and
  publishers, and, when recorded, the recorder matched with every publisher it records) and
  has held for ``start_delay``; after ``start_timeout`` without it the run gives up (exit 1).
* **stepping** (:meth:`~LockstepProtocol.command`): the first command after a state answers
  it; the plant steps once with it and publishes the next state. A second command for the
  same state is refused (counted as rejected, the first one stays). An unusable command
  (non-finite, absurd) answers the state too: the last valid command is held until the
  watchdog nulls the valve.
* **resend** (:meth:`~LockstepProtocol.poll_resend`): a state unanswered for
  ``resend_timeout`` is published again (the same sample), so a restarted controller picks it
  up.
* **coasting** (:meth:`~LockstepProtocol.poll_coast`, :meth:`~LockstepProtocol.coast_tick`):
  no command at all for ``command_grace``: the plant steps on in real time with the valve at
  null (a ticker at the control period calls ``coast_tick``), one missing command counted
  per step. The first usable command then stops the ticker (**resync**); the commands that
  answer the states published while coasting are collected for ``resync_settle`` and the
  newest of them answers the current step, and lockstep resumes.

The node supplies the callbacks: ``publish(k, clock)`` publishes the state of step k (and
``/clock`` = t_k when ``clock``), ``start_ticker()`` / ``stop_ticker()`` run ``coast_tick``
at the control period, ``on_done(code)`` ends the run (0: ``stop_time`` reached; 1: the start
gate timed out).
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import time
from typing import Callable, Iterable, List, Optional, Protocol, Tuple

from ehservo_ros.core.paramspec import param
from ehservo_ros.core.station import Log, PlantStation, quiet

__all__ = ['GateRow', 'LockstepParams', 'LockstepProtocol', 'Phase', 'Stats', 'references_due']

#: one condition of the start gate: ``(what, have, need)``
GateRow = Tuple[str, int, int]


@dataclass(frozen=True)
class LockstepParams:
    """Start-up gate of the lockstep handshake."""

    wait_subscribers: int = param(1, 'subscriptions on the state topic required before step 0',
                                  '-', low=0, high=100)
    wait_clock_subscribers: int = param(0, 'subscriptions on /clock required before step 0',
                                        '-', low=0, high=100)
    wait_command_subscribers: int = param(1, 'subscriptions on the command topic (this node '
                                          'included) required before step 0', '-', low=0,
                                          high=100)
    wait_command_publishers: int = param(1, 'publishers matched on the command topic before '
                                         'step 0', '-', low=0, high=100)
    start_delay: float = param(0.3, 'wall time to wait after the graph is complete, so that '
                               'every reader is matched', 's', low=0.0, high=60.0)
    resend_timeout: float = param(1.0, 'republish the current state when its command has not '
                                  'come for this wall time (a restarted controller picks it '
                                  'up); 0 never', 's', low=0.0, high=3600.0)
    start_timeout: float = param(0.0, 'give up (exit 1) if the graph is not complete after '
                                 'this wall time; 0 waits forever', 's', low=0.0, high=3600.0)
    command_grace: float = param(5.0, 'no command for this wall time: the plant steps on in '
                                 'real time with the valve at null (coasting), counting each '
                                 'missing command, instead of waiting for a dead controller '
                                 'forever; 0 waits forever', 's', low=0.0, high=3600.0)
    resync_settle: float = param(0.3, 'when commands return while coasting: wall time to '
                                 'collect the answers to the states published while coasting '
                                 'before lockstep resumes with the newest one', 's',
                                 low=0.0, high=60.0)
    clock_every: int = param(10, 'publish /clock at every n-th step (and at step 0, at '
                             'stop_time and with a resend); keep the command node '
                             'node.lookahead at least this', 'steps', low=1, high=10000)


def references_due(next_k: int, clock_k: Optional[int], lookahead: int) -> range:
    """
    Return the steps whose reference a lockstep command node publishes now.

    Every step up to ``clock_k + lookahead`` not published yet (``next_k`` is the first),
    from step 0 before the first ``/clock`` (the plant starts there), but none before
    ``clock_k``: the plant has published that step's state, so an earlier reference can
    never be used. That matters for a command node restarted while the plant runs on: it
    starts at the current step instead of publishing the whole history first (thousands of
    references, during which the controller answers with null commands and the plant runs
    on, so that the references lag behind; ``test_faults_lockstep.py``).
    """
    start = next_k if clock_k is None else max(next_k, clock_k)
    return range(start, (clock_k or 0) + lookahead + 1)


class Phase(enum.Enum):
    """Where the protocol is."""

    GATE = 'gate'
    STEPPING = 'stepping'
    COASTING = 'coasting'
    RESYNC = 'resync'
    DONE = 'done'


class Stats(Protocol):
    """What the protocol records in the node's loop statistics (``nodes.loopstats``)."""

    rejected: int

    def tick(self, now: Optional[float] = None) -> float:
        """Mark the start of one loop iteration."""

    def computed(self, start: float) -> None:
        """Record the compute time since ``start``."""

    def latency(self, seconds: float) -> None:
        """Record one round-trip latency."""


class _NoStats:
    rejected = 0

    def tick(self, now=None):
        return now

    def computed(self, start):
        pass

    def latency(self, seconds):
        pass


def _nothing() -> None:
    pass


class LockstepProtocol:
    """
    The plant's side of lockstep (see the module docstring).

    Parameters
    ----------
    station : PlantStation
        The plant it steps.
    params : LockstepParams
        Gate, resend and coasting settings.
    publish : callable
        ``publish(k, clock)``: publish the state of step k, and /clock when ``clock``.
    graph : callable
        ``graph()`` returns the start gate's ``(what, have, need)`` rows.
    stop : int or None
        The step at which the run stops (:func:`~ehservo_ros.core.station.stop_step`).
    clock : callable
        Monotonic wall time [s] (``time.perf_counter``); injected in tests.
    start_ticker, stop_ticker : callable
        Start and stop calling :meth:`coast_tick` at the control period.
    on_done : callable
        ``on_done(code)`` once the run ends: 0 at ``stop``, 1 when the start gate timed out.
    log : callable
        ``log(level, text)``.
    stats : Stats, optional
        The node's loop statistics.

    Attributes
    ----------
    phase : Phase
    resends, coasts, missing_commands, resync_discarded : int
        Counters for diagnostics.
    t_first_step : float or None
        ``clock()`` when step 0 was published.

    """

    def __init__(self, station: PlantStation, params: LockstepParams, *,
                 publish: Callable[[int, bool], None], graph: Callable[[], Iterable[GateRow]],
                 stop: Optional[int] = None, clock: Callable[[], float] = time.perf_counter,
                 start_ticker: Callable[[], None] = _nothing,
                 stop_ticker: Callable[[], None] = _nothing,
                 on_done: Callable[[int], None] = lambda code: None, log: Log = quiet,
                 stats: Optional[Stats] = None):
        self.station = station
        self.params = params
        self.publish = publish
        self.graph = graph
        self.stop = stop
        self.clock = clock
        self.start_ticker = start_ticker
        self.stop_ticker = stop_ticker
        self.on_done = on_done
        self.log = log
        self.stats = stats if stats is not None else _NoStats()
        self.phase = Phase.GATE
        self.resends = 0
        self.coasts = 0
        self.missing_commands = 0
        self.resync_discarded = 0
        self.t_first_step: Optional[float] = None
        now = clock()
        self._gate_t0 = now
        self._gate_logged = now
        self._gate_since: Optional[float] = None
        self._last_command = now
        # clock() when the state now waiting for its command was published; None: answered
        self._waiting_since: Optional[float] = None
        self._resync_since: Optional[float] = None
        self._resync_u = 0.0

    # -- state -------------------------------------------------------------------------------
    @property
    def started(self) -> bool:
        """Whether step 0 has been published."""
        return self.phase is not Phase.GATE

    @property
    def finished(self) -> bool:
        """Whether the run reached its stop step (or gave up at the gate)."""
        return self.phase is Phase.DONE

    @property
    def coasting(self) -> bool:
        """Whether the plant is coasting or resynchronising (no controller in the loop)."""
        return self.phase in (Phase.COASTING, Phase.RESYNC)

    def gate_rows(self) -> List[GateRow]:
        """Return the start gate's conditions as they are now."""
        return list(self.graph())

    def counters(self) -> dict:
        """Return the protocol's counters for diagnostics (the documented key names)."""
        return {'coasting': self.coasting, 'coasts': self.coasts,
                'missing_commands': self.missing_commands,
                'resync_discarded': self.resync_discarded, 'resends': self.resends}

    def _publish(self, *, clock: bool = False, waiting: bool = True) -> None:
        k = self.station.k
        due = clock or k % self.params.clock_every == 0 or self.station.reached(self.stop)
        # the time before publishing: the answer can come back before publish() returns
        self._waiting_since = self.clock() if waiting else None
        self.publish(k, due)

    def _check_stop(self) -> None:
        if self.phase is not Phase.DONE and self.station.reached(self.stop):
            self.phase = Phase.DONE
            self.on_done(0)

    # -- start gate --------------------------------------------------------------------------
    def poll_gate(self) -> None:
        """Publish step 0 once the graph is complete and has settled (call every 20 ms)."""
        if self.phase is not Phase.GATE:
            return
        gate = self.params
        now = self.clock()
        rows = self.gate_rows()
        if not all(have >= need for _, have, need in rows):
            self._gate_since = None
            if now - self._gate_logged > 5.0:
                self._gate_logged = now
                self.log('info', 'lockstep: waiting for the graph: ' + ', '.join(
                    f'{what} {have}/{need}' for what, have, need in rows))
            if gate.start_timeout and now - self._gate_t0 > gate.start_timeout:
                self.log('error', 'lockstep start gate timed out: graph incomplete: ' + ', '.join(
                    f'{what} {have}/{need}' for what, have, need in rows if have < need))
                self.phase = Phase.DONE
                self.on_done(1)
            return
        if self._gate_since is None:
            self._gate_since = now
        if now - self._gate_since < gate.start_delay:
            return
        self.phase = Phase.STEPPING
        self._last_command = now
        self.t_first_step = self.stats.tick()
        if self.t_first_step is None:
            self.t_first_step = now
        self._publish(clock=True)
        self._check_stop()

    # -- stepping ----------------------------------------------------------------------------
    def command(self, value: object) -> None:
        """Take one command from the controller (see the module docstring for the rules)."""
        now = self.clock()
        verdict = self.station.take(value)
        self._last_command = now
        if self.coasting:
            self._coast_command(verdict)
            return
        if verdict.accepted:
            u = verdict.value
        else:
            # an unusable command counts as missing: the last valid one stays until the
            # watchdog nulls the valve
            self.stats.rejected += 1
            self.log('warning', f'command {value!r} rejected ({verdict.reason})', throttle=1.0)
            u = self.station.u
        waiting, self._waiting_since = self._waiting_since, None
        if waiting is not None:
            self.stats.latency(now - waiting)
        if self.phase is not Phase.STEPPING:
            return
        if waiting is None:
            # a second command for the same step: keep the first (documented rule)
            self.stats.rejected += 1
            return
        self.stats.tick(now)
        self.station.hold(u)
        self.station.advance()
        self.stats.computed(now)
        self._publish()
        self._check_stop()

    def poll_resend(self) -> None:
        """Republish step k when its command is overdue (call every 100 ms)."""
        timeout = self.params.resend_timeout
        if self.phase is not Phase.STEPPING or timeout <= 0.0 or self._waiting_since is None:
            return
        if self.clock() - self._waiting_since < timeout:
            return
        self.resends += 1
        self.log('warning', f'lockstep: no command for step {self.station.k} after '
                 f'{timeout:g} s, republishing its state', throttle=5.0)
        self._publish(clock=True)

    # -- coasting ----------------------------------------------------------------------------
    def poll_coast(self) -> None:
        """Start coasting after the grace period; resume once the commands settle (50 ms)."""
        gate = self.params
        now = self.clock()
        if self.phase is Phase.STEPPING:
            if gate.command_grace > 0.0 and now - self._last_command > gate.command_grace:
                self._start_coast()
        elif self.phase is Phase.RESYNC and self._resync_since is not None \
                and now - self._resync_since >= gate.resync_settle:
            self._end_coast()

    def _start_coast(self) -> None:
        self.phase = Phase.COASTING
        self.coasts += 1
        self.station.expire()
        # nobody will answer the states published so far
        self._waiting_since = None
        self.log('error', f'lockstep: no command for {self.params.command_grace:g} s at step '
                 f'{self.station.k}: stepping on in real time with the valve at null (command '
                 'watchdog) until commands return')
        self.start_ticker()

    def coast_tick(self) -> None:
        """Coasting: one step with the valve at null, one missing command counted."""
        if self.phase is not Phase.COASTING:
            return
        self.missing_commands += 1
        self.station.advance()
        self._publish(waiting=False)
        self._check_stop()

    def _coast_command(self, verdict) -> None:
        """Take a command while coasting (it answers some state published while coasting)."""
        if not verdict.accepted:
            return
        self._resync_u = verdict.value
        if self.phase is Phase.COASTING:
            # stop stepping; the newest answer after the settle time is the current step's
            self.phase = Phase.RESYNC
            self._resync_since = self.clock()
            self.stop_ticker()
        else:
            self.resync_discarded += 1

    def _end_coast(self) -> None:
        self.phase = Phase.STEPPING
        self.station.watchdog.feed()
        self.station.hold(self._resync_u)
        self.log('warning', f'lockstep: commands are back at step {self.station.k} after '
                 f'{self.missing_commands} missing commands: lockstep resumes')
        self._last_command = self.clock()
        self.station.advance()
        self._publish()
        self._check_stop()
