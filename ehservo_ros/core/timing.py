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

import numpy as np

from .paramspec import param, ParameterError, validate

__all__ = ['TimingParams', 'TimingModel', 'TimingEvents', 'fit_latencies',
           'MissingCommandRule', 'HOLD_RULES', 'Z99']

# the standard normal's 99th percentile: p99 = median * exp(Z99 * sigma) for a log-normal
Z99 = 2.3263478740408408
HOLD_RULES = ('last', 'horizon', 'null')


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
    def late(self):
        """Return whether the answer to state k missed its deadline ``t_k + dt``."""
        return ~(self.arrival < self.dt)

    @property
    def miss_pct(self):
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

    def __init__(self, params, dt):
        self.params = validate(params)
        if not dt > 0.0:
            raise ParameterError(f"parameter 'dt' = {dt!r} is out of range: allowed 0 < value")
        self.dt = float(dt)

    def events(self, n_steps):
        """Return the :class:`TimingEvents` of ``n_steps`` steps (same seed, same events)."""
        p, dt = self.params, self.dt
        rng = np.random.default_rng(p.seed)
        n = int(n_steps)
        t = np.arange(n) * dt
        base = p.latency * np.exp(p.jitter * rng.standard_normal(n))
        # the command hop back is half the round trip; the state's age at the controller
        # is the rest (used by the backlog rule below)
        state_age = 0.5 * base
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


def fit_latencies(latency, dt, *, seed=0, repeat_after=1.5e-3, lost=0):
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
        raise ParameterError('parameter \'latency\': fewer than 10 on-time samples, nothing '
                             'to fit the latency to')
    on = lat[ok]
    median = float(np.median(on))
    sigma = float(np.log(np.percentile(on, 99) / median) / Z99) if median > 0 else 0.0
    late = finite & (lat >= dt)
    # runs of consecutive late commands
    edges = np.diff(np.concatenate([[0], late.astype(int), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    durations = []
    for a, b in zip(starts, ends):
        # the stall began when the first late command was due and ended when the last one
        # of the run arrived (minus its on-time hop back)
        durations.append(max(lat[b - 1] + (b - 1 - a) * dt - 0.5 * median, dt))
    total = lat.size * dt
    return TimingParams(
        latency=median, jitter=max(sigma, 0.0),
        stall_rate=len(durations) / total,
        stall_mean=float(np.mean(durations)) if durations else 5.0e-3,
        stall_max=float(max(durations)) if durations else 0.05,
        loss=min(1.0, n_lost / lat.size), repeat_after=repeat_after, seed=int(seed))


class MissingCommandRule:
    """
    The command a plant applies over each period, given the commands that have arrived.

    Commands are indexed by the step of the state they answer. Per period ``k`` the caller
    says either :meth:`fresh` (the answer to state k came in time: apply it) or
    :meth:`missing` (the deadline passed without it); late answers to older states go to
    :meth:`late` (they become the command held). The rules for a missing command
    (``hold``), the held command being the answer to state ``j < k``:

    * ``'last'``: that command stays applied (a drive holding its set value; the old rule);
    * ``'horizon'``: the controller sent with its command the commands it predicts for the
      periods after ``j`` (docs/interface.md); period ``k`` applies the ``(k - j)``-th, the
      last one beyond the horizon. Without a horizon it is ``'last'``;
    * ``'null'``: the valve to null (0 V).

    Parameters
    ----------
    hold : {'last', 'horizon', 'null'}
        The rule for a missing command.

    """

    def __init__(self, hold='horizon'):
        if hold not in HOLD_RULES:
            raise ParameterError(f"parameter 'hold' = {hold!r} is not allowed: one of "
                                 + ', '.join(repr(h) for h in HOLD_RULES))
        self.hold = hold
        self.reset()

    def reset(self):
        """Forget every command: null until the first one."""
        self.u = 0.0
        self.k = None
        self.horizon = ()

    def late(self, k, u, horizon=None):
        """Take the answer ``u`` to the older state ``k``: it becomes the one held."""
        self.k, self.u = k, u
        self.horizon = tuple(horizon) if horizon is not None else ()

    def fresh(self, k, u, horizon=None):
        """Take the answer ``u`` to state ``k`` in time for period k; return ``u``."""
        self.late(k, u, horizon)
        return u

    def missing(self, k):
        """Return the command to apply over period ``k``, whose answer has not come."""
        if self.hold == 'null':
            return 0.0
        if self.hold == 'horizon' and self.horizon and self.k is not None and k > self.k:
            return self.horizon[min(k - self.k, len(self.horizon)) - 1]
        return self.u
