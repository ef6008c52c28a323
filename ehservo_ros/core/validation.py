"""
Rules for bad input on every topic, as pure functions of the values a message carries.

The nodes unpack a message and ask here whether to use it. The rules:

* A valve command that is NaN or infinite is **rejected** (the command counts as missing,
  so the plant's watchdog is not fed). A finite command beyond the command limit is
  **clamped** to the limit, except beyond ``absurd_factor`` times the limit, which is
  **rejected** as absurd (a unit or encoding error, not a saturating controller).
* A joint sample must carry the configured joint name, arrays of consistent lengths,
  finite values within absurd bounds, and a stamp not older than the last one accepted
  (out-of-order or duplicate stamps are rejected). A sample is used whole or not at all.
* A reference sample (r and its derivatives) must be finite and within absurd bounds, and
  its stamp newer than the last one accepted (``out_of_order`` otherwise); a message that
  names another joint is ``wrong_joint``, one with missing or extra array entries
  ``bad_length``; a reference batch (docs/interface.md) that is not evenly spaced from 0
  or holds a non-finite value is ``bad_batch``, and one bad sample refuses the batch.
* A setpoint (target angle) must be finite and within ``max_abs_target``; it is never
  clamped (a far target is a wrong target, not a saturated one).

Every verdict has a ``reason`` word the node counts in its diagnostics.
"""

from dataclasses import dataclass
import math
from typing import Any, Optional, Sequence

import numpy as np

__all__ = [
    'REASONS',
    'Verdict',
    'check_command',
    'check_commands',
    'check_joint_sample',
    'check_reference',
    'check_references',
    'check_setpoint',
    'InputCounters',
]

REASONS = ('ok', 'clamped', 'non_finite', 'absurd', 'bad_length', 'wrong_joint',
           'out_of_order', 'bad_batch')


@dataclass(frozen=True)
class Verdict:
    """
    Whether an input is used, and how.

    Attributes
    ----------
    accepted : bool
        Use the value (possibly clamped).
    value : object
        The value to use (a float, or a tuple for samples); None when rejected.
    reason : str
        One of :data:`REASONS`.

    """

    accepted: bool
    value: Any
    reason: str


def check_command(u: Any, *, limit: float, absurd_factor: float = 100.0) -> 'Verdict':
    """
    Judge a valve command ``u`` [V] against the command ``limit`` [V].

    Returns
    -------
    Verdict
        Accepted (``'ok'`` or ``'clamped'``) with the value to apply, or rejected
        (``'non_finite'``, ``'absurd'``) with value None.

    """
    try:
        u = float(u)
    except (TypeError, ValueError):
        return Verdict(False, None, 'non_finite')
    if not math.isfinite(u):
        return Verdict(False, None, 'non_finite')
    if abs(u) > absurd_factor * limit:
        return Verdict(False, None, 'absurd')
    if abs(u) > limit:
        return Verdict(True, math.copysign(limit, u), 'clamped')
    return Verdict(True, u, 'ok')


def check_commands(values: Any, *, limit: float, absurd_factor: float = 100.0) -> 'Verdict':
    """
    Judge valve commands ``values`` [V] at once, as :func:`check_command` judges each.

    Returns
    -------
    Verdict
        Accepted when every value is (``'clamped'`` if one was), with the array to apply;
        rejected with the reason of the worst (``'non_finite'``, then ``'absurd'``) and
        value None. An empty or non-numeric input is ``'non_finite'``.

    """
    try:
        u = np.asarray(values, dtype=float).ravel()
    except (TypeError, ValueError):
        return Verdict(False, None, 'non_finite')
    if not u.size or not np.all(np.isfinite(u)):
        return Verdict(False, None, 'non_finite')
    if np.any(np.abs(u) > absurd_factor * limit):
        return Verdict(False, None, 'absurd')
    clamped = np.clip(u, -limit, limit)
    return Verdict(True, clamped, 'clamped' if np.any(clamped != u) else 'ok')


def check_joint_sample(names: Sequence[str], position: Sequence[float],
                       velocity: Sequence[float], effort: Sequence[float], *, joint: str,
                       stamp_ns: int, last_stamp_ns: Optional[int] = None,
                       max_abs_position: float = 1e9, max_abs_velocity: float = 1e4,
                       max_abs_effort: float = 1e7) -> 'Verdict':
    """
    Judge one ``sensor_msgs/JointState``-like sample for the joint named ``joint``.

    Parameters
    ----------
    names, position, velocity, effort : sequence
        The message's arrays; ``position`` must match ``names`` in length, ``velocity``
        and ``effort`` too (the plant publishes all three).
    joint : str
        The joint this node controls.
    stamp_ns : int
        The sample's stamp [ns].
    last_stamp_ns : int, optional
        Stamp of the last accepted sample; an older or equal stamp is out of order.
    max_abs_position, max_abs_velocity, max_abs_effort : float
        Absurd bounds [rad], [rad/s], [N*m].

    Returns
    -------
    Verdict
        ``value`` is ``(angle, speed, torque)`` when accepted.

    """
    names = list(names)
    n = len(names)
    if len(position) != n or len(velocity) != n or len(effort) != n:
        return Verdict(False, None, 'bad_length')
    if joint not in names:
        return Verdict(False, None, 'wrong_joint')
    i = names.index(joint)
    values = (float(position[i]), float(velocity[i]), float(effort[i]))
    if not all(math.isfinite(v) for v in values):
        return Verdict(False, None, 'non_finite')
    if abs(values[0]) > max_abs_position or abs(values[1]) > max_abs_velocity \
            or abs(values[2]) > max_abs_effort:
        return Verdict(False, None, 'absurd')
    if last_stamp_ns is not None and stamp_ns <= last_stamp_ns:
        return Verdict(False, None, 'out_of_order')
    return Verdict(True, values, 'ok')


def check_reference(values: Sequence[float], *, max_abs: float = 1e9) -> 'Verdict':
    """Judge a reference sample ``(r, rd, rdd, rddd)``; finite and within ``max_abs``."""
    try:
        values = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        return Verdict(False, None, 'non_finite')
    if not all(math.isfinite(v) for v in values):
        return Verdict(False, None, 'non_finite')
    if any(abs(v) > max_abs for v in values):
        return Verdict(False, None, 'absurd')
    return Verdict(True, values, 'ok')


def check_references(rows: Any, *, max_abs: float = 1e9) -> 'Verdict':
    """
    Judge reference samples ``(r, rd, rdd, rddd)``, one per row, as :func:`check_reference`.

    Returns
    -------
    Verdict
        Accepted with the last sample's values (a tuple) when every one is; else the reason
        of the first failing check over all of them (``'non_finite'``, then ``'absurd'``).

    """
    try:
        a = np.asarray(rows, dtype=float).reshape(-1, 4)
    except (TypeError, ValueError):
        return Verdict(False, None, 'non_finite')
    if not len(a) or not np.all(np.isfinite(a)):
        return Verdict(False, None, 'non_finite')
    if np.any(np.abs(a) > max_abs):
        return Verdict(False, None, 'absurd')
    return Verdict(True, tuple(float(v) for v in a[-1]), 'ok')


def check_setpoint(target: Any, *, max_abs: float) -> 'Verdict':
    """Judge a target angle [rad]: finite and ``|target| <= max_abs``, else rejected."""
    try:
        target = float(target)
    except (TypeError, ValueError):
        return Verdict(False, None, 'non_finite')
    if not math.isfinite(target):
        return Verdict(False, None, 'non_finite')
    if abs(target) > max_abs:
        return Verdict(False, None, 'absurd')
    return Verdict(True, target, 'ok')


class InputCounters:
    """Count verdicts per reason, for diagnostics."""

    def __init__(self):
        self.counts = dict.fromkeys(REASONS, 0)

    def add(self, verdict: 'Verdict') -> 'Verdict':
        """Count ``verdict``; return it (so a call can wrap a check)."""
        self.counts[verdict.reason] += 1
        return verdict

    @property
    def rejected(self) -> int:
        """Count the rejected inputs."""
        return sum(v for k, v in self.counts.items() if k not in ('ok', 'clamped'))
