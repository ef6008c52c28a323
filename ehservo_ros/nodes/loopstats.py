"""
Loop statistics of a node, published on ``/diagnostics`` at a low rate.

:class:`LoopStats` records, per loop iteration, the wall-clock period since the previous
iteration, the compute time, and (where the node measures it) the round-trip latency; it
counts missed deadlines, stale inputs and rejected messages. :meth:`LoopStats.status` turns
the counters and the percentiles of the current window into a
``diagnostic_msgs/DiagnosticStatus`` whose key names are the documented contract
(docs/interface.md).
"""

import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np

__all__ = ['LoopStats', 'diagnostics_array', 'status_values']

# Samples kept per window for percentiles; older ones are dropped (memory stays bounded).
WINDOW = 20000


def _pct(samples, q):
    return float(np.percentile(samples, q)) if samples else float('nan')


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
        self._periods = []
        self._compute = []
        self._latency = []
        self._t0 = time.perf_counter()

    def tick(self, now=None):
        """Mark the start of one loop iteration; return ``now`` (perf_counter seconds)."""
        now = time.perf_counter() if now is None else now
        if self._last is not None:
            self._add(self._periods, now - self._last)
        self._last = now
        self.steps += 1
        return now

    def computed(self, start):
        """Record the compute time since ``start`` (a :func:`time.perf_counter` value)."""
        self._add(self._compute, time.perf_counter() - start)

    def latency(self, seconds):
        """Record one round-trip latency sample [s]."""
        self._add(self._latency, seconds)

    @staticmethod
    def _add(buf, value):
        buf.append(value)
        if len(buf) > WINDOW:
            del buf[:len(buf) - WINDOW]

    def summary(self):
        """Return the statistics as a dict of floats and ints (us for times)."""
        per = self._periods
        out = {
            'steps': self.steps,
            'missed_deadlines': self.missed_deadlines,
            'stale_inputs': self.stale_inputs,
            'rejected_messages': self.rejected,
            'uptime_s': time.perf_counter() - self._t0,
            'period_nominal_us': self.period * 1e6,
            'period_mean_us': float(np.mean(per)) * 1e6 if per else float('nan'),
            'period_jitter_us': float(np.std(per)) * 1e6 if per else float('nan'),
            'period_max_us': float(np.max(per)) * 1e6 if per else float('nan'),
            'compute_mean_us': float(np.mean(self._compute)) * 1e6 if self._compute
            else float('nan'),
            'compute_p99_us': _pct(self._compute, 99) * 1e6,
            'compute_max_us': float(np.max(self._compute)) * 1e6 if self._compute
            else float('nan'),
            'latency_p50_us': _pct(self._latency, 50) * 1e6,
            'latency_p99_us': _pct(self._latency, 99) * 1e6,
        }
        out.update(self.extra)
        return out

    def latency_samples(self):
        """Return the latency samples of the window [s] (for benchmarks)."""
        return list(self._latency)

    def status(self, hardware_id='ehservo'):
        """Return a ``DiagnosticStatus`` with the summary as key/values."""
        return DiagnosticStatus(
            level=self.level, name=self.name, message=self.message or 'running',
            hardware_id=hardware_id, values=status_values(self.summary()))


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
