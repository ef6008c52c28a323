"""
Timing faults of the real-time loop, offline: command latency, jitter, stalls, lost commands.

In real time (docs/interface.md, "Real time") the plant publishes the state of step k at its
tick ``t_k`` and steps as soon as the command answering that state arrives; the simulated
step is computed at once, so a command that arrives before the next tick acts exactly as in
lockstep. A command not there by the next tick ``t_k + dt`` is a missed deadline and the
plant steps with what it holds (:class:`MissingCommandRule`). This module makes those
events reproducible without ROS:

* :class:`TimingParams` / :class:`TimingModel`: a seeded, deterministic model of when each
  command arrives, relative to the tick of the state it answers. A latency that is
  log-normal around ``latency`` with spread ``jitter`` (the middleware hops and the control
  law), plus *stalls*: a process descheduled by other work (a busy core) holds every answer
  due in the stall until its end, then they arrive together, in order (reliable, in-order
  delivery). Each command is lost with probability ``loss``. A state that reaches the
  controller more than ``repeat_after`` late is answered with the controller's previous
  command without computing (``controller_node``'s backlog rule).
* :func:`fit_latencies`: the model's parameters from measured per-step latencies (a
  real-time bag's state stamps and command log times,
  :func:`ehservo_ros.analysis.bagdata.command_latencies`), so that the offline loop predicts
  the run: the on-time part gives the log-normal, runs of late commands give the stalls.
* :class:`MissingCommandRule`: what the plant (or a rig driver) applies over a period whose
  command is late or lost; the plant node and the offline loop call the same object.

Chosen by measurement (docs/realtime.md): a late command is replaced by the horizon the
controller sent with its last command (``hold: horizon``), falling back to holding the last
command where no horizon was sent (``hold: last``, the old rule).
"""

from dataclasses import dataclass
import math
from typing import Any, Iterable, Optional

import numpy as np

from .paramspec import param, ParameterError, validate
from .reference import Reference

__all__ = ['TimingParams', 'TimingModel', 'TimingEvents', 'fit_latencies',
           'MissingCommandRule', 'CommandHorizon', 'HorizonParams', 'HorizonSender',
           'state_answer', 'extrapolate', 'horizon_knots', 'refine_knots',
           'expand_horizon', 'first_trip', 'HOLD_RULES', 'LATE_AFTER', 'Z99']

# the standard normal's 99th percentile: p99 = median * exp(Z99 * sigma) for a log-normal
Z99 = 2.3263478740408408
HOLD_RULES = ('last', 'horizon', 'null')
# a state that reaches the controller this many periods after its stamp is late (a backlog)
LATE_AFTER = 1.5


@dataclass(frozen=True)
class TimingParams:
    """Seeded model of command arrival (see the module text); SI units."""

    latency: float = param(3.0e-4, 'median command latency: state published -> its command '
                           'received, outside stalls', 's', low=0.0, high=1.0)
    jitter: float = param(0.3, 'log-normal spread sigma of the latency (p99 = latency * '
                          'exp(2.326 sigma))', '-', low=0.0, high=10.0)
    stall_rate: float = param(0.0, 'stalls per second (a process descheduled by other work)',
                              '1/s', low=0.0, high=1e4)
    stall_mean: float = param(5.0e-3, 'mean stall duration (exponential)', 's', low=0.0,
                              high=10.0)
    stall_max: float = param(0.05, 'longest stall (the exponential is clipped here)', 's',
                             low=0.0, high=10.0)
    loss: float = param(0.0, 'probability that a command is lost', '-', low=0.0, high=1.0)
    state_share: float = param(0.5, 'share of the latency outside stalls that the state '
                               'takes to reach the controller (its age there; the rest is '
                               'the command back)', '-', low=0.0, high=1.0)
    repeat_after: float = param(1.5e-3, 'a state that reaches the controller this late is '
                                'answered with its previous command (controller_node: 1.5 '
                                'periods); 0 never', 's', low=0.0, high=10.0)
    seed: int = param(0, 'seed of the random generator', '-', low=0, high=2 ** 63 - 1)


@dataclass(frozen=True)
class TimingEvents:
    """
    When every command of a run arrives, as arrays over the steps ``k``.

    Attributes
    ----------
    arrival : numpy.ndarray, shape (K,)
        Arrival time of the answer to state k, minus ``t_k`` [s]; ``inf`` if lost.
    repeat : numpy.ndarray of bool, shape (K,)
        The controller answered state k with its previous command (backlog rule).
    dt : float
        Control period [s].

    """

    arrival: np.ndarray
    repeat: np.ndarray
    dt: float

    @property
    def late(self) -> np.ndarray:
        """Return whether the answer to state k missed its deadline ``t_k + dt``."""
        return ~(self.arrival < self.dt)

    @property
    def miss_pct(self) -> float:
        """Return the missed deadlines [% of steps]."""
        return 100.0 * float(np.mean(self.late)) if self.arrival.size else math.nan


class TimingModel:
    """
    Deterministic arrival times of the commands (:class:`TimingParams`, seeded).

    Parameters
    ----------
    params : TimingParams
        The model.
    dt : float
        Control period [s].

    """

    def __init__(self, params: TimingParams, dt: float) -> None:
        self.params = validate(params)
        if not dt > 0.0:
            raise ParameterError(f"parameter 'dt' = {dt!r} is out of range: allowed 0 < value")
        self.dt = float(dt)

    def events(self, n_steps: int) -> TimingEvents:
        """Return the :class:`TimingEvents` of ``n_steps`` steps (same seed, same events)."""
        p, dt = self.params, self.dt
        rng = np.random.default_rng(p.seed)
        n = int(n_steps)
        t = np.arange(n) * dt
        base = p.latency * np.exp(p.jitter * rng.standard_normal(n))
        # the state's age at the controller is its share of the round trip (used by the
        # backlog rule below); the rest is the command's way back
        state_age = p.state_share * base
        arrival = t + base
        if p.stall_rate > 0.0 and p.stall_mean > 0.0 and n:
            count = rng.poisson(p.stall_rate * (n * dt + p.stall_max))
            starts = np.sort(rng.uniform(-p.stall_max, n * dt, count))
            ends = starts + np.minimum(rng.exponential(p.stall_mean, count), p.stall_max)
            starts, ends = _merge(starts, ends)
            # a state reaching the stalled controller waits until the stall ends
            reach = t + state_age
            i = np.searchsorted(starts, reach, side='right') - 1
            inside = (i >= 0) & (reach < ends[np.maximum(i, 0)])
            end = ends[np.maximum(i, 0)]
            arrival = np.where(inside, end + (base - state_age), arrival)
            state_age = np.where(inside, end - t, state_age)
        # reliable, in-order delivery: no answer overtakes an earlier one
        arrival = np.maximum.accumulate(arrival) if n else arrival
        repeat = (state_age > p.repeat_after) if p.repeat_after > 0.0 \
            else np.zeros(n, dtype=bool)
        arrival = arrival - t
        if p.loss > 0.0:
            arrival[rng.random(n) < p.loss] = math.inf
        return TimingEvents(arrival=arrival, repeat=repeat, dt=dt)


def _merge(starts, ends):
    """Merge overlapping intervals (``starts`` sorted); return the merged starts and ends."""
    if not starts.size:
        return starts, ends
    ends = np.maximum.accumulate(ends)
    new = np.concatenate([[True], starts[1:] > ends[:-1]])
    last = np.concatenate([new[1:], [True]])
    return starts[new], ends[last]


def fit_latencies(latency: Any, dt: float, *, seed: int = 0, repeat_after: float = 1.5e-3,
                  lost: int = 0, state_age: Optional[float] = None) -> TimingParams:
    """
    Fit :class:`TimingParams` to measured per-step command latencies.

    The on-time part (latency below ``dt``) gives the log-normal: its median and, from its
    99th percentile, the spread. Every run of consecutive late commands is one stall; its
    length is the extra time the last command of the run took beyond the on-time median
    plus the steps of the run, so that a stall model with that mean and rate reproduces the
    measured misses.

    Parameters
    ----------
    latency : array_like
        Latency of each step's command [s] (state published -> command received), in step
        order; NaN or inf for a command that never came.
    dt : float
        Control period [s].
    seed : int
        Seed of the fitted model.
    repeat_after : float
        The controller's backlog threshold [s] (see :class:`TimingParams`).
    lost : int
        Commands lost (e.g. ``commands_lost`` of the plant's diagnostics) if ``latency``
        does not show them.
    state_age : float, optional
        Median age of the states at the controller [s] (its ``latency_p50_us``): with the
        median latency it gives ``state_share`` (default 0.5).

    Returns
    -------
    TimingParams

    """
    lat = np.asarray(latency, dtype=float).ravel()
    if lat.size < 10:
        raise ParameterError(f"parameter 'latency' has {lat.size} samples: allowed at least 10")
    finite = np.isfinite(lat)
    n_lost = int(np.count_nonzero(~finite)) + int(lost)
    ok = finite & (lat < dt)
    if np.count_nonzero(ok) < 10:
        raise ParameterError("parameter 'latency': fewer than 10 on-time samples, nothing "
                             'to fit the latency to')
    on = lat[ok]
    median = float(np.median(on))
    sigma = float(np.log(np.percentile(on, 99) / median) / Z99) if median > 0 else 0.0
    late = finite & (lat >= dt)
    # runs of consecutive late commands
    edges = np.diff(np.concatenate([[0], late.astype(int), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    runs = []
    for a, b in zip(starts, ends):
        # the stall began when the first late command was due and ended when the last one
        # of the run arrived (minus its on-time hop back)
        runs.append(max(lat[b - 1] + (b - 1 - a) * dt - 0.5 * median, dt))
    total = lat.size * dt
    # a loop seconds behind is beyond any stall model: clipped at the parameters' range
    durations = np.minimum(runs, 10.0)
    all_median = float(np.median(lat[finite])) if finite.any() else median
    share = 0.5 if state_age is None or not all_median > 0 else \
        min(max(state_age / all_median, 0.0), 1.0)
    return TimingParams(
        state_share=share, latency=median, jitter=min(max(sigma, 0.0), 10.0),
        stall_rate=min(len(durations) / total, 1e4),
        stall_mean=float(np.mean(durations)) if len(durations) else 5.0e-3,
        stall_max=float(np.max(durations)) if len(durations) else 0.05,
        loss=min(1.0, n_lost / lat.size), repeat_after=repeat_after, seed=int(seed))


class MissingCommandRule:
    """
    The command a plant applies over each period, given the commands that have arrived.

    Commands are indexed by the step of the state they answer. Per period ``k`` the caller
    either has the answer to state k in time (:meth:`fresh`: apply it), or the deadline
    passed without it (:meth:`missing`); answers to older states that come late go to
    :meth:`command` (they become the command held). The rules for a missing command
    (``hold``), the newest command received being ``u_j``, the answer to state ``j < k``:

    * ``'last'``: ``u_j`` stays applied (a drive holding its set value; the old rule);
    * ``'horizon'``: the controller also sends, now and then, the feed-forward it predicts
      for the periods ``h .. h + H`` after a state ``h`` (:class:`CommandHorizon`,
      :meth:`set_horizon`; docs/interface.md). Period ``k`` then applies the predicted
      feed-forward plus the feedback of the last command, decaying by ``feedback`` per
      period::

          u = ff[k - h] + feedback ** (k - j) * (u_j - ff[j - h])

      Beyond the horizon, or without a horizon covering ``j``, it is ``'last'``;
    * ``'null'``: the valve to null (0 V).

    Parameters
    ----------
    hold : {'last', 'horizon', 'null'}
        The rule for a missing command.
    feedback : float
        Decay per period of the held feedback under ``'horizon'`` (0 drops it, 1 holds it).

    """

    def __init__(self, hold: str = 'horizon', feedback: float = 0.5) -> None:
        if hold not in HOLD_RULES:
            raise ParameterError(f"parameter 'hold' = {hold!r} is not allowed: one of "
                                 + ', '.join(repr(h) for h in HOLD_RULES))
        if not 0.0 <= feedback <= 1.0:
            raise ParameterError(f"parameter 'feedback' = {feedback!r} is out of range: "
                                 'allowed 0 <= value <= 1')
        self.hold = hold
        self.feedback = float(feedback)
        self.reset()

    def reset(self) -> None:
        """Forget every command and horizon: null until the first command."""
        self.u = 0.0
        self.k: Optional[int] = None
        self.horizon_k: Optional[int] = None
        self.ff: Optional[np.ndarray] = None

    def command(self, k: int, u: float) -> None:
        """Take the answer ``u`` to state ``k`` (late or not): it becomes the one held."""
        self.k, self.u = k, u

    def fresh(self, k: int, u: float) -> float:
        """Take the answer ``u`` to state ``k`` in time for period k; return ``u``."""
        self.command(k, u)
        return u

    def set_horizon(self, k: int, ff: Any) -> None:
        """Take the feed-forward ``ff[i]`` predicted for period ``k + i``, i = 0 .. H."""
        ff = np.asarray(ff, dtype=float)
        if ff.ndim == 0 or ff.shape[0] < 1:
            raise ParameterError("parameter 'ff': a horizon needs at least one value")
        if self.horizon_k is None or k >= self.horizon_k:
            self.horizon_k, self.ff = k, ff

    def covers(self, k: int) -> bool:
        """
        Whether a horizon predicts period ``k`` (then the plant's watchdog is not counting).

        The command watchdog nulls the valve ``cmd_timeout_steps`` periods after the last
        command, or after the end of the horizon that came with it, whichever is later.
        """
        h, j, ff = self.horizon_k, self.k, self.ff
        return (self.hold == 'horizon' and h is not None and j is not None and ff is not None
                and h <= j < k and k - h < ff.shape[0])

    def missing(self, k: int) -> float:
        """Return the command to apply over period ``k``, whose answer has not come."""
        if self.hold == 'null':
            return 0.0
        h, j, ff = self.horizon_k, self.k, self.ff
        # covers(k) implies h, j and ff set; the test again tells mypy so
        if self.covers(k) and h is not None and j is not None and ff is not None:
            return ff[k - h] + self.feedback ** (k - j) * (self.u - ff[j - h])
        # beyond the horizon: the last command (the watchdog's count has begun)
        return self.u


def horizon_knots(steps: int, knot: int = 1, breaks: Iterable[int] = ()) -> np.ndarray:
    """
    Return the periods ``0, knot, 2 knot, ..., steps`` a horizon carries (``steps`` always).

    ``breaks`` are further periods (inside the horizon) where the prediction jumps, with the
    period before each: a line across a jump would smear it over a whole knot interval.
    The horizon message holds the prediction at its knots only; the plant interpolates
    linearly between them (:func:`expand_horizon`), as any trajectory consumer does between
    two points. Building and reading message points is most of a horizon's cost in Python
    (docs/realtime.md), so a sparse horizon costs a fraction of a full one.
    """
    steps, knot = int(steps), int(knot)
    if steps < 0 or knot < 1:
        raise ParameterError(f'horizon knots: steps = {steps!r} >= 0 and knot = {knot!r} >= 1 '
                             'required')
    index = set(range(0, steps + 1, knot)) | {steps}
    index |= {b for i in breaks for b in (int(i) - 1, int(i)) if 0 <= b <= steps}
    return np.array(sorted(index))


def refine_knots(ff: Any, knots: Any, tolerance: float) -> np.ndarray:
    """
    Return ``knots`` with the periods added where the line between them misses ``ff``.

    A period whose linear interpolation is more than ``tolerance`` [V] off becomes a knot,
    until none is: the one-period spike of the friction feed-forward at a speed reversal is
    kept exactly, neither lost nor smeared over a knot interval.
    """
    ff = np.asarray(ff, dtype=float)
    # a mask, not np.union1d: its first call imports numpy.ma, 9-14 ms of CPU in a fresh
    # interpreter (docs/realtime.md) and 22 ms inside the first horizon of every real-time
    # run (2026-12-23), which left the next 20 states unanswered; a mask is cheaper anyway
    knot = np.zeros(len(ff), dtype=bool)
    knot[np.asarray(knots)] = True
    while True:
        index = np.flatnonzero(knot)
        bad = np.abs(expand_horizon(index, ff[index]) - ff) > tolerance
        if not bad.any():
            return index
        knot |= bad


def expand_horizon(index: Any, values: Any) -> np.ndarray:
    """
    Return the horizon for every period ``0 .. index[-1]`` from its knots (linear).

    ``values`` has one row per knot (shape (K,) or (K, N)); the result one row per period.
    At a knot the value is the knot's own, exactly, so the controller's copy of the rule and
    the plant's agree bit for bit.
    """
    index = np.asarray(index, dtype=float)
    values = np.asarray(values, dtype=float)
    periods = np.arange(int(index[-1]) + 1, dtype=float)
    if values.ndim == 1:
        return np.interp(periods, index, values)
    return np.stack([np.interp(periods, index, column) for column in values.T], axis=1)


def extrapolate(ref: Reference, tau: Any, *, jerk_time: float = math.inf) -> Reference:
    """
    Return the reference ``ref`` carried ``tau`` [s] ahead with its jerk held (Taylor).

    The jerk is held for ``jerk_time`` [s] at most, then zero (a shaped reference's jerk
    lasts only while its acceleration ramps: held for long, it would carry the
    acceleration far beyond any limit). ``tau`` may be an array of leads (shape (L,)) and
    the fields of ``ref`` arrays of a batch (shape (N,)); the result's fields then have
    shape (L,) or (L, N).
    """
    tau = np.asarray(tau, dtype=float)
    r, rd, rdd, j = (np.asarray(v, dtype=float) for v in (ref.r, ref.rd, ref.rdd, ref.rddd))
    if r.ndim and tau.ndim:
        tau = tau[:, None]
    tj = np.minimum(tau, jerk_time)
    rest = tau - tj
    return Reference(
        r=r + tau * rd + tau ** 2 / 2.0 * rdd
        + j * (tj ** 3 / 6.0 + tj ** 2 / 2.0 * rest + tj * rest ** 2 / 2.0),
        rd=rd + tau * rdd + j * (tj ** 2 / 2.0 + tj * rest),
        rdd=rdd + tj * j, rddd=np.where(rest > 0.0, 0.0, j + 0.0 * tau))


class CommandHorizon:
    """
    The feed-forward a controller predicts for the periods after a state.

    For period ``k + i`` (``i = 0 .. steps``) the prediction is what the same control law
    (a second instance of it for ``steps + 1`` columns, reset at every call so that its own
    state stays untouched) gives on the reference carried ``i`` periods ahead with its jerk
    held (:func:`extrapolate`), with the axis exactly on that reference (its angle, speed
    and the hydraulic torque that carries it): the command that keeps the axis on the
    reference, i.e. the feed-forward. One prediction costs about ten control updates, so it
    is made every ``every`` periods only, after the command is out.

    Parameters
    ----------
    config : ControllerConfig or str
        The controller's configuration.
    plant_params : PlantParams
        The model the controller is built for.
    dt : float
        Control period [s].
    steps : int
        Periods predicted beyond the current one.
    every : int
        Periods between predictions.
    knot, tolerance : int, float
        Periods between two points of the horizon message, and the largest error [V] of the
        line between them (:func:`refine_knots` adds points where it would be exceeded; knot
        1: every period).
    batch : int, optional
        Columns of a batch (the prediction then has shape (steps + 1, batch)).
    jerk_time : float
        The reference's jerk is held this long [s] in the extrapolation (:func:`extrapolate`).
    preview : int
        Periods of the true future reference an offline caller passes to :meth:`predict`
        (``future``; the closed-loop runner evaluates its signal): what a reference batch
        gives the controller node (at least :func:`~.reference.batch_preview`: 21 for
        batches of 30 periods sent every 10). 0: none.

    """

    def __init__(self, config: Any, plant_params: Any, *, dt: float, steps: int = 50,
                 every: int = 5, knot: int = 1, tolerance: float = 0.001,
                 batch: Optional[int] = None, jerk_time: float = 0.01,
                 preview: int = 0) -> None:
        from .controllers import make_controller
        from .controllers.model import ModelTerms
        if not 1 <= int(steps) <= 1000:
            raise ParameterError(f"parameter 'steps' = {steps!r} is out of range: allowed "
                                 '1 <= value <= 1000')
        if not 1 <= int(every) <= int(steps):
            raise ParameterError(f"parameter 'every' = {every!r} is out of range: allowed "
                                 f'1 <= value <= steps ({steps})')
        self.steps = int(steps)
        self.every = int(every)
        self.dt = float(dt)
        self.model = ModelTerms(plant_params)
        self.batch = batch
        self.controller = make_controller(config, plant_params, dt=dt,
                                          batch=(self.steps + 1) * (batch or 1))
        self.lead = np.arange(self.steps + 1) * self.dt
        self.jerk_time = float(jerk_time)
        self.preview = max(0, min(int(preview), self.steps + 1))
        self.tolerance = float(tolerance)
        # the extrapolated jerk ends after jerk_time: the prediction jumps there
        self.base_knots = horizon_knots(self.steps, knot,
                                        breaks=np.flatnonzero(self.lead > self.jerk_time)[:1])
        # the knots of the last scalar prediction (what the message carries)
        self.knots = np.arange(self.steps + 1)
        self.reset()

    def reset(self) -> None:
        """Make the next call predict."""
        self.last_k: Optional[int] = None

    def due(self, k: int) -> bool:
        """Whether a prediction is due at state ``k``."""
        return self.last_k is None or k - self.last_k >= self.every or k < self.last_k

    def future_reference(self, ref: Reference, future: Optional[Reference] = None
                         ) -> Reference:
        """
        Return the reference for ``t + i dt``, i = 0 .. steps.

        ``future`` (scalar fields as arrays of m <= steps + 1 samples, for i = 0 .. m - 1:
        the reference a batch carries) is used as it is; beyond it, and without it, the
        last known sample is carried ahead with its jerk held (:func:`extrapolate`).
        Extrapolated from one sample, a 5 Hz sine's horizon ran past its peaks: offline,
        up to 5.9 points of amplitude error over lockstep, at most 1.0 with the batch's
        future (``python benchmarks/late_commands.py --design horizon_fb0.5_bw100
        --preview 0``, against the default; docs/realtime.md, "The horizon on the batch's
        future").
        """
        m = 0 if future is None or np.ndim(ref.r) else min(len(future.r), self.steps + 1)
        if future is None or m < 2:
            return extrapolate(ref, self.lead, jerk_time=self.jerk_time)
        last = Reference(*(float(np.asarray(v)[m - 1]) for v in
                           (future.r, future.rd, future.rdd, future.rddd)))
        ext = extrapolate(last, self.lead[m - 1:] - self.lead[m - 1], jerk_time=self.jerk_time)
        return Reference(*(np.concatenate([np.asarray(f, dtype=float)[:m - 1], e])
                           for f, e in zip((future.r, future.rd, future.rdd, future.rddd),
                                           (ext.r, ext.rd, ext.rdd, ext.rddd))))

    def feedforward(self, t: float, ref: Reference,
                    future: Optional[Reference] = None) -> np.ndarray:
        """
        Return the feed-forward predicted for ``t + i dt``, i = 0 .. steps (one row each).

        On the reference of :meth:`future_reference`. With ``knot`` > 1 the result is
        linear between knots (:func:`refine_knots`; those of the last scalar call in
        :attr:`knots`): what the plant makes of the message.
        """
        from .plant import Measurement
        fut = self.future_reference(ref, future)
        shape = fut.r.shape
        fut = Reference(*(np.ravel(v) for v in (fut.r, fut.rd, fut.rdd, fut.rddd)))
        m = self.model
        torque = m.inertia * fut.rdd + m.damping * fut.rd + m.friction_torque(fut.rd)
        self.controller.reset()
        times = np.ravel(np.broadcast_to(
            t + (self.lead[:, None] if len(shape) == 2 else self.lead), shape))
        u = self.controller.update(times, Measurement(angle=fut.r, speed=fut.rd,
                                                      torque=torque), fut)
        u = np.asarray(u, dtype=float).reshape(shape)
        if len(self.base_knots) == self.steps + 1:
            return u
        if u.ndim == 1:
            self.knots = refine_knots(u, self.base_knots, self.tolerance)
            return expand_horizon(self.knots, u[self.knots])
        return np.stack([expand_horizon(k, c[k]) for c in u.T
                         for k in [refine_knots(c, self.base_knots, self.tolerance)]], axis=1)

    def predict(self, k: int, t: float, ref: Reference,
                future: Optional[Reference] = None) -> Optional[np.ndarray]:
        """Return the prediction after state ``k`` at ``t`` when one is due, else None."""
        if not self.due(k):
            return None
        self.last_k = k
        return self.feedforward(t, ref, future)


def first_trip(result: Any, safety: Any = None, *, column: int = 0,
               every_state: bool = False) -> Any:
    """
    Return the first trip the nodes would latch on a closed-loop run, or None.

    The plant's checks (:meth:`~ehservo_ros.core.safety.TripMonitor.check_state`: speed,
    load pressure) at every step, and the controller's following error on the true angle at
    the states it updates on, as the real-time nodes run them: a state that reached the
    controller late (``events.repeat``: a backlog after a stall, answered without an update)
    is not judged, because the node answers it without the check (``controller_node``,
    ``state_answer``). ``every_state`` judges every state (the model before 2026-12-23,
    which tripped during stalls longer than about 0.2 s, when no live controller checks).

    Parameters
    ----------
    result : ClosedLoopResult
        The run.
    safety : SafetyParams, optional
        The limits (default: the shipped ones).
    column : int
        The plant of a batch.
    every_state : bool
        Judge the following error at every state, updated or not.

    Returns
    -------
    Fault or None

    """
    from .safety import SafetyParams, TripMonitor
    plant = TripMonitor(SafetyParams() if safety is None else safety)
    ctl = TripMonitor(plant.params)
    x, err = result.x[column], result.error[column]
    ev = result.events
    judged = np.ones(len(result.t), dtype=bool) if ev is None or every_state else \
        ~np.asarray(ev.repeat[:len(result.t)], dtype=bool)
    for k, t in enumerate(result.t):
        fault = plant.check_state(t, float(x[1, k]), float(x[2, k]), float(x[0, k])) or \
            (ctl.check_following(t, float(err[k])) if judged[k] else None)
        if fault is not None:
            return fault
    return None


@dataclass(frozen=True)
class HorizonParams:
    """The command horizon of real time (``node.horizon.*`` of controller and plant)."""

    steps: int = param(50, 'real time: periods of predicted feed-forward the controller '
                       'sends (0: none; the plant then holds the last command)', 'steps',
                       low=0, high=1000)
    every: int = param(5, 'real time: periods between two horizons', 'steps', low=1,
                       high=1000)
    knot: int = param(5, 'real time: periods between two points of a horizon (the plant '
                      'interpolates linearly between them; 1: every period)', 'steps', low=1,
                      high=1000)
    tolerance: float = param(0.001, 'real time: largest error of the line between two points '
                             'of a horizon (more points where it would be exceeded)', 'V',
                             low=0.0, high=10.0)
    topic: str = param('/valve_command_horizon', 'horizon topic '
                       '(trajectory_msgs/JointTrajectory, effort [V])')
    feedback: float = param(0.5, "decay per missing period of the last command's feedback",
                            '-', low=0.0, high=1.0)
    missing_command: str = param('horizon', 'plant, real time: the command over a period '
                                 'whose answer is late (horizon: predicted feed-forward plus '
                                 'decaying feedback; last: hold the last; null: 0 V)',
                                 choices=HOLD_RULES)


def state_answer(age: float, dt: float, *, stale_timeout: float, cmd_timeout_steps: int,
                 horizon_steps: int = 0, late_after: float = LATE_AFTER) -> str:
    """
    Return how the controller answers a joint state that reached it ``age`` [s] old.

    ``'stale'``: a null command. A state is stale once the plant has nulled the valve for
    want of commands: its watchdog (``cmd_timeout_steps``) counts from the end of the last
    horizon (``horizon_steps`` periods; 0 without horizons), so after ``horizon_steps +
    cmd_timeout_steps`` periods, and never before ``stale_timeout`` (issue 15: the
    controller commands null on stale states, e.g. the backlog after a lost link).
    ``'late'`` beyond ``late_after`` periods: a state of a backlog after a short stall,
    answered at once without a control update by the late-command rule
    (:class:`HorizonSender`), i.e. with what the plant applies meanwhile. Else ``'fresh'``:
    a control update.
    """
    if age > max(stale_timeout, (horizon_steps + cmd_timeout_steps) * dt):
        return 'stale'
    if age > late_after * dt:
        return 'late'
    return 'fresh'


class HorizonSender:
    """
    The controller's side of the late-command rule: its answers, numbered, and the horizons.

    Every answer to a joint state counts one state (:meth:`command` for a computed or null
    one, :meth:`late` for one of a backlog). A late state is answered with what the plant
    applies meanwhile (the same :class:`MissingCommandRule` over the controller's own
    commands and horizons), not with the last command.

    Parameters
    ----------
    predictor : CommandHorizon, optional
        The feed-forward predictor (None: no horizons; a late state gets the last command).
    feedback : float
        The rule's decay of the held feedback per period.

    """

    def __init__(self, predictor: Optional[CommandHorizon] = None, feedback: float = 0.5):
        self.predictor = predictor
        self.rule = MissingCommandRule('horizon' if predictor is not None else 'last',
                                       feedback)
        self.index = -1

    def reset(self) -> None:
        """Forget the commands and horizons (after a trip or stale inputs)."""
        self.rule.reset()
        if self.predictor is not None:
            self.predictor.reset()

    def command(self, u: float) -> None:
        """Record the command ``u`` sent for the next state."""
        self.index += 1
        self.rule.command(self.index, u)

    def late(self) -> float:
        """Return the answer to the next state, one of a backlog (the rule's command)."""
        self.index += 1
        return float(self.rule.missing(self.index))

    def predict(self, t: float, ref: Reference,
                future: Optional[Reference] = None) -> Optional[np.ndarray]:
        """Return the horizon after the last command when one is due, else None."""
        if self.predictor is None:
            return None
        ff = self.predictor.predict(self.index, t, ref, future)
        if ff is not None:
            self.rule.set_horizon(self.index, ff)
        return ff
