"""The reference a controller tracks: angle and its first three time derivatives."""

from dataclasses import dataclass
import math
from typing import Any, Optional, Sequence

import numpy as np

__all__ = ['CLOCK_TOLERANCE', 'Reference', 'ReferenceBatch', 'batch_preview', 'hermite_jerk',
           'reference_time', 'stack_references']

# stamps of a state and of a reference batch that disagree with the batch's arrival by more
# than this [s] are taken to be on two clocks (see :func:`reference_time`)
CLOCK_TOLERANCE = 0.1


@dataclass(frozen=True)
class Reference:
    """
    Reference angle and derivatives at one instant (floats) or many (arrays).

    The SMC of the seed (eq. 31) needs ``r'''``; signals provide all four exactly.

    Attributes
    ----------
    r : float or numpy.ndarray
        Angle [rad].
    rd : float or numpy.ndarray
        Speed [rad/s].
    rdd : float or numpy.ndarray
        Acceleration [rad/s^2].
    rddd : float or numpy.ndarray
        Jerk [rad/s^3].

    """

    r: Any
    rd: Any = 0.0
    rdd: Any = 0.0
    rddd: Any = 0.0

    def carried(self, d: Any) -> 'Reference':
        """
        Return the reference ``d`` [s] later, its jerk held (``r + r' d + r'' d^2 / 2 + ...``).

        Exact for the shaped setpoints, whose jerk is constant over each period; fields and
        ``d`` may be arrays (broadcast).
        """
        return Reference(self.r + d * (self.rd + d * (self.rdd / 2.0 + d * self.rddd / 6.0)),
                         self.rd + d * (self.rdd + d * self.rddd / 2.0),
                         self.rdd + d * self.rddd, self.rddd)


def stack_references(refs: Sequence[Reference]) -> Reference:
    """Return one :class:`Reference` whose fields are the arrays of ``refs``' fields."""
    return Reference(*(np.array([getattr(x, f) for x in refs], dtype=float)
                       for f in ('r', 'rd', 'rdd', 'rddd')))


def batch_preview(batch: int, batch_span: int) -> int:
    """
    Return the fewest periods of future reference a controller holds from batches on time.

    A batch of ``batch_span`` periods sent every ``batch`` periods (command node's
    ``node.batch``, ``node.batch_span``): in its last period before the next one arrives the
    controller has ``batch_span - batch + 1`` of its samples left (21 for the defaults 10
    and 30).
    """
    if not 1 <= int(batch) <= int(batch_span):
        raise ValueError(f'batch = {batch!r} must be >= 1 and <= batch_span = {batch_span!r}')
    return int(batch_span) - int(batch) + 1


def hermite_jerk(p0: Any, v0: Any, a0: Any, p1: Any, v1: Any, a1: Any, h: float) -> Any:
    """
    Return the third derivative at 0 of the quintic Hermite segment on ``[0, h]``.

    The quintic matching position, speed and acceleration at both ends has the cubic
    coefficient ``c3 = (20 (p1 - p0) - (8 v1 + 12 v0) h - (3 a0 - a1) h^2) / (2 h^3)``;
    r'''(0) = 6 c3. Exact for polynomials up to degree 5. Floats or arrays.
    """
    c3 = (20.0 * (p1 - p0) - (8.0 * v1 + 12.0 * v0) * h - (3.0 * a0 - a1) * h * h) \
        / (2.0 * h ** 3)
    return 6.0 * c3


@dataclass(frozen=True)
class ReferenceBatch:
    """
    References for the instants ``t0 + i h``, i = 0..n-1: what one reference message holds.

    In real time the command node publishes, every few periods, the samples of the next
    periods (docs/interface.md, "Reference batches"); a single reference is a batch of one.
    The controller takes the reference at the time of the joint state it answers, from the
    stamps when they share a clock (:func:`reference_time`, :meth:`sample`), else counted
    from the message's arrival on its own clock (:meth:`at`).

    Attributes
    ----------
    refs : tuple of Reference
        The samples, each with its r''' over the period to the next point.
    h : float
        Sample spacing [s] (the control period).

    """

    refs: Sequence[Reference]
    h: float

    @classmethod
    def from_points(cls, r: Any, rd: Any, rdd: Any, h: float) -> 'ReferenceBatch':
        """
        Build the batch of the trajectory points ``(r, rd, rdd)`` at ``i h``, i = 0..n.

        Every point but the last becomes a sample; the last only closes the period before
        it. The r''' of sample i is ``(rdd[i+1] - rdd[i]) / h``: exact for the shaped
        setpoints (the shaper's jerk is constant over each period), zero across a jump
        that a signal reports with zero derivatives (the step profile; the quintic Hermite
        segment would make it a spike of 60 jump / h^3), and r''' half a period later
        for smooth signals (a 5 Hz sine: 1.6 % of its jerk amplitude at 1 ms). Needs at
        least two points and ``h > 0``.
        """
        r, rd, rdd = (np.asarray(v, dtype=float).ravel() for v in (r, rd, rdd))
        if not r.size == rd.size == rdd.size or r.size < 2:
            raise ValueError(f'a reference batch needs >= 2 points with r, rd and rdd each '
                             f'(got {r.size}, {rd.size}, {rdd.size})')
        if not (math.isfinite(h) and h > 0.0):
            raise ValueError(f'reference batch spacing h = {h!r} must be finite and > 0')
        jerk = np.diff(rdd) / h
        refs = tuple(Reference(float(a), float(b), float(c), float(d))
                     for a, b, c, d in zip(r[:-1], rd[:-1], rdd[:-1], jerk))
        return cls(refs, float(h))

    def at(self, tau: float) -> Reference:
        """Return the sample of the period ``tau`` [s] after the first (held at both ends)."""
        i = int(tau // self.h) if tau > 0.0 else 0
        return self.refs[min(i, len(self.refs) - 1)]

    def sample(self, tau: float) -> Reference:
        """
        Return the reference ``tau`` [s] after the first instant.

        The sample of the period ``i`` that ``tau`` falls in, carried forward by ``d = tau -
        i h`` with its own derivatives (``r + r' d + r'' d^2 / 2 + r''' d^3 / 6``, r''' held
        over the period: exact for the shaped setpoints, whose jerk is constant over each
        period). Held at both ends, as :meth:`at`.
        """
        n = len(self.refs)
        i = int(tau // self.h) if tau > 0.0 else 0
        if i >= n or tau <= 0.0:
            return self.refs[min(i, n - 1)]
        return self.refs[i].carried(tau - i * self.h)

    def ahead(self, tau: float, n: int) -> Optional[Reference]:
        """
        Return the references at ``tau + i h``, i = 0 .. n - 1, that the batch still holds.

        As :meth:`sample` (fields as arrays), ending with the batch's last sample; None when
        fewer than two are left.
        """
        i0 = int(tau // self.h) if tau > 0.0 else 0
        d = tau - i0 * self.h if tau > 0.0 else 0.0
        refs = self.refs[i0:i0 + int(n)]
        if len(refs) < 2:
            return None
        return stack_references(refs).carried(d)

    def stale(self, tau: float, timeout: float) -> bool:
        """
        Whether the batch is too old ``tau`` [s] after its first instant.

        Once it has run out (past its last sample's period), and never before ``timeout``:
        a batch of one is stale after ``timeout``, as a single reference always was.
        """
        return tau > max((len(self.refs) - 1) * self.h, timeout)


def reference_time(state_ns: int, batch_ns: int, since_arrival: float, *,
                   tolerance: float = CLOCK_TOLERANCE) -> 'tuple[float, bool]':
    """
    Return ``(tau, on_stamps)``: when, after a batch's first instant, a joint state was taken.

    On one clock (one computer, or clocks kept together by chrony or PTP) that is the
    stamps' difference: the state stamped ``state_ns`` gets the reference of its own
    instant, as in lockstep, whatever the two messages' latencies. Sampling by arrival
    instead lagged the reference by the batch's latency plus the controller's delay in
    taking it: -6.9 and -7.3 deg at 5 Hz live against -0.8 deg by the stamps
    (docs/realtime.md). When the stamps' difference and the time ``since_arrival`` [s]
    differ by more than ``tolerance`` [s] they are taken to be on two clocks (or a stall
    outlasted the tolerance), and ``since_arrival`` is returned with ``on_stamps`` False.
    """
    tau = (int(state_ns) - int(batch_ns)) * 1e-9
    if abs(tau - since_arrival) > tolerance:
        return float(since_arrival), False
    return tau, True
