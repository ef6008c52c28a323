"""
Loop statistics of a node, published on ``/diagnostics`` at a low rate.

:class:`LoopStats` records, per loop iteration, the wall-clock period since the previous
iteration, the compute time, and (where the node measures it) the round-trip latency; it
counts missed deadlines, stale inputs and rejected messages. :meth:`LoopStats.status` turns
the counters and the percentiles of the current window into a
``diagnostic_msgs/DiagnosticStatus`` whose key names are the documented contract
(docs/interface.md). :class:`AnswerTracker` pairs the plant's commands with the states they
answer, for that latency.
"""

import collections
import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np

__all__ = ['AnswerTracker', 'LoopStats', 'SampleWindow', 'diagnostics_array', 'status_values']

# Samples kept per window for percentiles; older ones are dropped (memory stays bounded).
WINDOW = 20000


class SampleWindow:
    """
    The last ``size`` samples of one quantity, in a ring buffer, and their statistics.

    The statistics are computed on the buffer in place. The node's diagnostics did it on
    Python lists, converting 20000 samples to an array eight times per call: about 12 times
    the cost (``python benchmarks/diagnostics_cost.py``, ``diagnostics_ratio``), which held
    the controller's only thread long enough for a burst of missed deadlines every second
    at SCHED_FIFO (a temporary trace: docs/realtime.md, "Where the misses came from").

    Parameters
    ----------
    size : int
        Samples kept; the oldest is overwritten first.

    """

    __slots__ = ('_buf', '_count', '_next')

    def __init__(self, size=WINDOW):
        self._buf = np.empty(int(size))
        self._count = 0
        self._next = 0

    def __len__(self):
        return self._count

    def add(self, value):
        """Append one sample (overwriting the oldest when full)."""
        buf, i = self._buf, self._next
        buf[i] = value
        self._next = i + 1 if i + 1 < len(buf) else 0
        if self._count < len(buf):
            self._count += 1

    def values(self):
        """Return the samples, oldest first (a copy)."""
        if self._count < len(self._buf):
            return self._buf[:self._count].copy()
        return np.concatenate((self._buf[self._next:], self._buf[:self._next]))

    def _filled(self):
        return self._buf[:self._count]

    def mean(self):
        """Return the mean of the samples; NaN when empty."""
        return float(self._filled().mean()) if self._count else math.nan

    def std(self):
        """Return the standard deviation (population, as :func:`numpy.std`); NaN if empty."""
        return float(self._filled().std()) if self._count else math.nan

    def largest(self):
        """Return the largest sample; NaN when empty."""
        return float(self._filled().max()) if self._count else math.nan

    def percentiles(self, *qs):
        """
        Return the ``qs`` percentiles [0, 100], as :func:`numpy.percentile` (linear).

        One partial sort (:func:`numpy.partition`) for all of them; NaN when empty.
        """
        if not self._count:
            return [math.nan] * len(qs)
        n = self._count
        pos = [q / 100.0 * (n - 1) for q in qs]
        kth = sorted({int(math.floor(p)) for p in pos} | {int(math.ceil(p)) for p in pos})
        part = np.partition(self._filled(), kth)
        out = []
        for p in pos:
            lo, hi = int(math.floor(p)), int(math.ceil(p))
            out.append(float(part[lo] + (part[hi] - part[lo]) * (p - lo)))
        return out


class LoopStats:
    """
    Counters and timing samples of one node's loop.

    Parameters
    ----------
    name : str
        ``DiagnosticStatus.name``, e.g. ``'ehservo/plant_node'``.
    period : float
        Nominal loop period [s]; 0 when the loop is event-driven (lockstep).

    """

    def __init__(self, name, period=0.0):
        self.name = name
        self.period = float(period)
        self.steps = 0
        self.missed_deadlines = 0
        self.stale_inputs = 0
        self.rejected = 0
        self.extra = {}
        self.message = ''
        self.level = DiagnosticStatus.OK
        self._last = None
        self._periods = SampleWindow()
        self._compute = SampleWindow()
        self._latency = SampleWindow()
        self._t0 = time.perf_counter()

    def tick(self, now=None):
        """Mark the start of one loop iteration; return ``now`` (perf_counter seconds)."""
        now = time.perf_counter() if now is None else now
        if self._last is not None:
            self._periods.add(now - self._last)
        self._last = now
        self.steps += 1
        return now

    def computed(self, start):
        """Record the compute time since ``start`` (a :func:`time.perf_counter` value)."""
        self._compute.add(time.perf_counter() - start)

    def latency(self, seconds):
        """Record one round-trip latency sample [s]."""
        self._latency.add(seconds)

    def summary(self):
        """Return the statistics as a dict of floats and ints (us for times)."""
        per, compute = self._periods, self._compute
        latency = self._latency.percentiles(50, 99)
        out = {
            'steps': self.steps,
            'missed_deadlines': self.missed_deadlines,
            'stale_inputs': self.stale_inputs,
            'rejected_messages': self.rejected,
            'uptime_s': time.perf_counter() - self._t0,
            'period_nominal_us': self.period * 1e6,
            'period_mean_us': per.mean() * 1e6,
            'period_jitter_us': per.std() * 1e6,
            'period_max_us': per.largest() * 1e6,
            'compute_mean_us': compute.mean() * 1e6,
            'compute_p99_us': compute.percentiles(99)[0] * 1e6,
            'compute_max_us': compute.largest() * 1e6,
            'latency_p50_us': latency[0] * 1e6,
            'latency_p99_us': latency[1] * 1e6,
        }
        out.update(self.extra)
        return out

    def latency_samples(self):
        """Return the latency samples of the window [s] (for benchmarks)."""
        return self._latency.values().tolist()

    def status(self, hardware_id='ehservo'):
        """Return a ``DiagnosticStatus`` with the summary as key/values."""
        return DiagnosticStatus(
            level=self.level, name=self.name, message=self.message or 'running',
            hardware_id=hardware_id, values=status_values(self.summary()))


class AnswerTracker:
    """
    Pair the commands a plant receives with the states they answer.

    A ``std_msgs/Float64`` command carries no stamp, but the controller answers every state
    once and in order, so the n-th command answers the n-th state still waiting. Three rules
    keep that pairing exact when commands go missing or the controller restarts:

    * a gap in the publisher's sequence numbers is that many lost commands: as many of the
      oldest waiting states will never be answered and are dropped (``lost``);
    * a command published before the oldest waiting state was published answers a state no
      longer waiting (dropped or expired) and pairs with none (``unpaired``);
    * the first command of a publisher (the first one, or a restarted controller's: its
      sequence restarts) answers what that controller received first, taken to be the newest
      state published before the command: the older waiting states were published before it
      listened and are dropped (``dropped``).

    A wrong guess in the last rule (a first command that was a late answer) pairs ahead of
    the truth; the second rule then skips the next command and the pairing is exact again.

    Parameters
    ----------
    maxlen : int
        States kept waiting at most; older ones are dropped first.

    """

    def __init__(self, maxlen=1000):
        self.waiting = collections.deque(maxlen=maxlen)
        self.lost = 0
        self.unpaired = 0
        self.dropped = 0
        self._seq = None

    def published(self, perf, wall_ns=None):
        """Record a state published at ``perf`` (perf_counter s) and ``wall_ns`` (system ns)."""
        self.waiting.append((perf, wall_ns))

    @property
    def pending(self):
        """Whether a published state has not been answered yet."""
        return bool(self.waiting)

    @property
    def newest(self):
        """Return the perf_counter publish time of the newest waiting state, or None."""
        return self.waiting[-1][0] if self.waiting else None

    def clear(self):
        """Forget every waiting state (nobody will answer them)."""
        self.waiting.clear()

    def _drop(self, count):
        count = min(count, len(self.waiting))
        for _ in range(count):
            self.waiting.popleft()
        return count

    def answer(self, now, *, source_ns=None, seq=None):
        """
        Take one command that arrived at ``now``; return the latency of its state [s] or None.

        Parameters
        ----------
        now : float
            Arrival time (perf_counter seconds).
        source_ns : int, optional
            The command's source timestamp (system ns, the middleware's message info).
        seq : int, optional
            The command's publication sequence number.

        Returns
        -------
        float or None
            ``now`` minus the publish time of the state it answers; None when it answers
            no waiting state.

        """
        if seq is not None:
            if self._seq is None or seq <= self._seq:
                if source_ns is not None:
                    older = sum(1 for _, wall in self.waiting
                                if wall is not None and wall <= source_ns)
                    self.dropped += self._drop(older - 1)
            elif seq > self._seq + 1:
                gap = seq - self._seq - 1
                self.lost += gap
                self._drop(gap)
            self._seq = seq
        if not self.waiting:
            return None
        wall = self.waiting[0][1]
        if source_ns is not None and wall is not None and source_ns < wall:
            self.unpaired += 1
            return None
        return now - self.waiting.popleft()[0]


def status_values(summary):
    """Return ``KeyValue`` pairs of a summary dict (floats with 6 significant digits)."""
    out = []
    for key, value in summary.items():
        text = f'{value:.6g}' if isinstance(value, float) else str(value)
        out.append(KeyValue(key=key, value=text))
    return out


def diagnostics_array(stamp, statuses):
    """Return a ``DiagnosticArray`` stamped ``stamp`` holding ``statuses``."""
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = list(statuses)
    return msg
