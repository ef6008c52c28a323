"""
Offline closed loop: plant + controller + reference at the control rate (default 1 kHz).

This is the oracle the ROS lockstep stack is compared against, so the order of one control
step is fixed and explicit (:meth:`ClosedLoop.step`)::

    t_k  = k * dt                        (k counts steps; no accumulated float sum)
    y_k  = plant.measure()               sensors on the state x(t_k) (quantised angle)
    r_k  = reference_at(signal, t_k)     r, r', r'', r''' evaluated, never differenced
    u_k  = controller.update(t_k, y_k, r_k)   saturated at +-command_limit
    plant.step(u_k)                      x(t_k) -> x(t_{k+1}), u_k held (ZOH), sub-stepped

Recorded per step: ``t_k``, ``x(t_k)``, ``y_k``, ``r_k``, ``u_k`` (so ``u_k`` acts on the
interval after ``t_k``). A batch runs N plants as the columns of one array, one signal and
one controller state per column.

Real-time timing faults (``timing=``, :mod:`ehservo_ros.core.timing`): the command computed
for state k arrives ``arrival[k]`` after ``t_k``. Only the commands that have arrived
before the next tick ``t_k + dt`` count for period k, in order: the answer to state k itself
is applied (as the real-time plant steps on it, exactly as in lockstep), an older one is
held, and when the answer to k has not come the plant's :class:`~ehservo_ros.core.timing.
MissingCommandRule` decides; the plant's command watchdog (``cmd_timeout_steps``) nulls the
valve after that many periods without any command (or predicted one). A state the
controller got too late is answered without an update (``repeat``): with its previous
command, or with what the rule predicts when the controller sends horizons. The same events for
every column of a batch. ``u`` then records the command applied, ``u_sent`` what the
controller sent. Without ``timing`` the loop is the lockstep oracle, unchanged.

The reference governor (``governor=``, :mod:`ehservo_ros.core.governor`), with timing
faults only (as in the nodes, real time only): where the controller updates on state k and
the governor finds the following error beyond its window, a signal that can be re-planned
(``resync``, e.g. :class:`~ehservo_ros.core.governor.GovernedSetpoints`) restarts from the
measured angle and speed at step ``k + replan_delay`` (the command node's next batch);
other signals are not re-planned, as the command node does not re-plan them.
"""

import collections
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from .controllers import make_controller
from .controllers.config import ControllerConfig
from .paramspec import ParameterError, update
from .plant import PlantSimulator
from .reference import Reference, stack_references
from .safety import CommandWatchdog
from .timing import MissingCommandRule, TimingModel

__all__ = ['reference_at', 'StepRecord', 'ClosedLoop', 'ClosedLoopResult', 'simulate']


def reference_at(signal: Any, t: float) -> Reference:
    """
    Evaluate ``signal`` at time ``t`` [s] as one :class:`Reference`.

    ``signal`` is an object with ``evaluate(t) -> Reference`` (its fields may already be
    arrays of N), or a sequence of such objects, one per plant of a batch (fields stacked).
    """
    if isinstance(signal, (list, tuple)):
        return stack_references([s.evaluate(t) for s in signal])
    return signal.evaluate(t)


@dataclass(frozen=True)
class StepRecord:
    """One control step: time, true state before the step, measurement, reference, command."""

    k: int
    t: float
    x: Any
    meas: Any
    ref: Reference
    u: Any
    sent: Any = None


@dataclass(frozen=True)
class ClosedLoopResult:
    """
    A closed-loop run; arrays are indexed ``[signal, time]`` (``x``: ``[signal, state, time]``).

    Attributes
    ----------
    t : numpy.ndarray, shape (K,)
        Control instants ``k dt`` [s].
    x : numpy.ndarray, shape (N, 5, K)
        True plant state at ``t_k`` (theta, omega, p_L, xv, dxv).
    angle, speed, torque : numpy.ndarray, shape (N, K)
        Measurements the controller saw [rad], [rad/s], [N*m].
    r, rd, rdd, rddd : numpy.ndarray, shape (N, K)
        Reference [rad] and its derivatives.
    u : numpy.ndarray, shape (N, K)
        Valve command [V] held over ``[t_k, t_k+1)``.
    dt : float
        Control period [s].
    u_sent : numpy.ndarray, shape (N, K), optional
        With timing faults: the command the controller sent for state k (``u`` is the one
        applied).
    events : TimingEvents, optional
        With timing faults: the arrival events of the run.

    """

    t: np.ndarray
    x: np.ndarray
    angle: np.ndarray
    speed: np.ndarray
    torque: np.ndarray
    r: np.ndarray
    rd: np.ndarray
    rdd: np.ndarray
    rddd: np.ndarray
    u: np.ndarray
    dt: float
    u_sent: Optional[np.ndarray] = None
    events: Any = None

    @property
    def theta(self) -> np.ndarray:
        """Return the true shaft angle [rad], shape (N, K)."""
        return self.x[:, 0, :]

    @property
    def omega(self) -> np.ndarray:
        """Return the true shaft speed [rad/s], shape (N, K)."""
        return self.x[:, 1, :]

    @property
    def error(self) -> np.ndarray:
        """Return the tracking error r - theta [rad] on the true angle, shape (N, K)."""
        return self.r - self.theta


class ClosedLoop:
    """
    The per-step closed loop (see the module text for the order of one step).

    Parameters
    ----------
    plant_params : PlantParams
        The plant; its ``integrator.step`` is the control period.
    controller : Controller or ControllerConfig or str
        A built controller (for this batch), or a config / kind to build one.
    signal : object or sequence
        The reference (see :func:`reference_at`).
    batch : int, optional
        Number of plants; defaults to ``len(signal)`` for a sequence, else scalar.
    x0 : array_like, optional
        Initial plant state (default rest).
    timing : TimingModel or TimingEvents, optional
        Real-time timing faults (module text); None: lockstep.
    steps : int, optional
        Steps to draw the events of a :class:`TimingModel` for (default 10 min of steps).
    hold : str
        The plant's rule for a missing command (:class:`MissingCommandRule`).
    horizon : CommandHorizon, optional
        The controller's predicted feed-forward: ``horizon.predict(k, t, ref)`` after each
        update returns it for periods k, k + 1, ... or None (the rule ``hold='horizon'``
        applies it).
    feedback : float
        The rule's decay of the held feedback per period (:class:`MissingCommandRule`).
    cmd_timeout_steps : int
        The plant's command watchdog (``safety.cmd_timeout_steps``).
    governor : ReferenceGovernor, optional
        The reference governor (module text); a batch is never governed.
    replan_delay : int
        Steps from the governor's request to the re-planned reference.

    """

    def __init__(self, plant_params: Any, controller: Any, signal: Any, *,
                 batch: Optional[int] = None, x0: Optional[np.ndarray] = None,
                 timing: Any = None, steps: Optional[int] = None, hold: str = 'last',
                 horizon: Any = None, feedback: float = 0.5, cmd_timeout_steps: int = 20,
                 governor: Any = None, replan_delay: int = 10):
        if batch is None and isinstance(signal, (list, tuple)):
            batch = len(signal)
        self.dt = plant_params.integrator.step
        self.batch = batch
        self.plant = PlantSimulator(plant_params, batch=batch)
        if isinstance(controller, (str, ControllerConfig)):
            controller = make_controller(controller, plant_params, dt=self.dt, batch=batch)
        self.controller = controller
        self.signal = signal
        self.x0 = x0
        if isinstance(timing, TimingModel):
            timing = timing.events(int(round(600.0 / self.dt)) if steps is None else steps)
        self.events = timing
        self.rule = MissingCommandRule(hold, feedback)
        # the controller's own copy: what it answers a backlog of old states with
        self._sent = MissingCommandRule('horizon' if horizon is not None else 'last', feedback)
        self.horizon = horizon
        self.watchdog = CommandWatchdog(cmd_timeout_steps)
        self.governor = governor if batch is None and hasattr(signal, 'resync') and \
            timing is not None else None
        if replan_delay < 1:
            raise ParameterError(f"parameter 'replan_delay' = {replan_delay!r} is out of "
                                 'range: allowed 1 <= value')
        self.replan_delay = int(replan_delay)
        self.reset()

    def reset(self) -> None:
        """Put the plant at ``x0`` (rest by default) and the controller at its initial state."""
        self.k = 0
        self.plant.reset(self.x0, 0.0)
        self.controller.reset()
        self.rule.reset()
        self._sent.reset()
        self.watchdog = CommandWatchdog(self.watchdog.timeout_steps)
        self._in_flight: collections.deque = collections.deque()
        if self.horizon is not None and hasattr(self.horizon, 'reset'):
            self.horizon.reset()
        if self.governor is not None:
            self.governor.reset()
            self.signal.reset()

    def _send(self, k, t, meas, ref):
        """Return the command (and horizon) the controller sends for state k."""
        if k >= self.events.arrival.size:
            raise ParameterError(f'the timing events cover {self.events.arrival.size} steps: '
                                 f'step {k} is beyond them (pass steps=)')
        if self.events.repeat[k] and self._sent.k is not None:
            # the backlog rule: the controller answers with what the plant would apply
            return self._sent.missing(k), None
        u = self.controller.update(t, meas, ref)
        if self.governor is not None and \
                self.governor.due(t, float(ref.r) - float(meas.angle)):
            self.signal.resync(k + self.replan_delay, float(meas.angle), float(meas.speed))
        self._sent.command(k, u)
        hz = None
        if self.horizon is not None:
            hz = self.horizon.predict(k, t, ref, self._future(k, t))
        if hz is not None:
            self._sent.set_horizon(k, hz)
        return u, hz

    def _future(self, k, t):
        """Return the signal's next ``horizon.preview`` references when a horizon is due."""
        n = getattr(self.horizon, 'preview', 0)
        due = getattr(self.horizon, 'due', None)
        if not n or isinstance(self.signal, (list, tuple)) or (due is not None and not due(k)):
            return None
        return stack_references([reference_at(self.signal, t + i * self.dt) for i in range(n)])

    def _applied(self, k, t, u, hz):
        """Deliver what has arrived by the next tick; return the command over period k."""
        ev = self.events
        if np.isfinite(ev.arrival[k]):
            self._in_flight.append((k, t + ev.arrival[k], u, hz))
        applied = None
        deadline = t + self.dt
        while self._in_flight and self._in_flight[0][1] < deadline:
            j, _, uj, hj = self._in_flight.popleft()
            self.watchdog.feed()
            # the horizon goes out right after its command and arrives with it
            if hj is not None:
                self.rule.set_horizon(j, hj)
            if j == k:
                applied = self.rule.fresh(j, uj)
            else:
                self.rule.command(j, uj)
        if applied is None:
            if self.rule.covers(k):
                self.watchdog.feed()
            applied = self.rule.missing(k)
        self.watchdog.tick()
        return 0.0 * np.asarray(applied) if self.watchdog.expired else applied

    def step(self) -> 'StepRecord':
        """Run one control step and return its :class:`StepRecord`."""
        t = self.k * self.dt
        x = self.plant.x
        meas = self.plant.measure()
        ref = reference_at(self.signal, t)
        if self.events is None:
            u = self.controller.update(t, meas, ref)
            self.plant.step(u)
            self.k += 1
            return StepRecord(k=self.k - 1, t=t, x=x, meas=meas, ref=ref, u=u)
        sent, hz = self._send(self.k, t, meas, ref)
        u = self._applied(self.k, t, sent, hz)
        self.plant.step(u)
        self.k += 1
        return StepRecord(k=self.k - 1, t=t, x=x, meas=meas, ref=ref, u=u, sent=sent)


def simulate(plant_params: Any, controller: Any, signal: Any, duration: float, *,
             dt: Optional[float] = None, batch: Optional[int] = None,
             x0: Optional[np.ndarray] = None, timing: Any = None, hold: str = 'last',
             horizon: Any = None, feedback: float = 0.5,
             cmd_timeout_steps: int = 20, governor: Any = None,
             replan_delay: int = 10) -> 'ClosedLoopResult':
    """
    Run the closed loop for ``duration`` [s] and return a :class:`ClosedLoopResult`.

    Parameters
    ----------
    plant_params : PlantParams
        The plant (sensor quantisation on by default).
    controller : Controller or ControllerConfig or str
        See :class:`ClosedLoop`.
    signal : object or sequence
        The reference; a sequence runs one plant per signal in one batch.
    duration : float
        Simulated time [s]; ``round(duration / dt)`` steps.
    dt : float, optional
        Control period = plant step [s]; default ``plant_params.integrator.step`` (1 ms).
    batch : int, optional
        Number of plants (see :class:`ClosedLoop`).
    x0 : array_like, optional
        Initial plant state.
    timing, hold, horizon, feedback, cmd_timeout_steps
        Real-time timing faults, see :class:`ClosedLoop` (default: none, lockstep).
    governor, replan_delay
        The reference governor, see :class:`ClosedLoop` (default: none).

    """
    if dt is not None:
        plant_params = update(plant_params, {'integrator.step': float(dt)})
    dt = plant_params.integrator.step
    if not duration > 0.0:
        raise ParameterError(f"parameter 'duration' = {duration!r} is out of range: "
                             'allowed 0 < value')
    n_steps = int(round(duration / dt))
    loop = ClosedLoop(plant_params, controller, signal, batch=batch, x0=x0, timing=timing,
                      steps=n_steps, hold=hold, horizon=horizon, feedback=feedback,
                      cmd_timeout_steps=cmd_timeout_steps, governor=governor,
                      replan_delay=replan_delay)
    n = 1 if loop.batch is None else loop.batch
    xs = np.empty((n, 5, n_steps))
    names = ['angle', 'speed', 'torque', 'r', 'rd', 'rdd', 'rddd', 'u']
    if timing is not None:
        names.append('u_sent')
    chans = {name: np.empty((n, n_steps)) for name in names}
    for k in range(n_steps):
        rec = loop.step()
        xs[:, :, k] = np.asarray(rec.x).reshape(5, n).T
        chans['angle'][:, k] = rec.meas.angle
        chans['speed'][:, k] = rec.meas.speed
        chans['torque'][:, k] = rec.meas.torque
        chans['r'][:, k] = rec.ref.r
        chans['rd'][:, k] = rec.ref.rd
        chans['rdd'][:, k] = rec.ref.rdd
        chans['rddd'][:, k] = rec.ref.rddd
        chans['u'][:, k] = rec.u
        if timing is not None:
            chans['u_sent'][:, k] = rec.sent
    return ClosedLoopResult(t=np.arange(n_steps) * dt, x=xs, dt=dt, events=loop.events,
                            **chans)
