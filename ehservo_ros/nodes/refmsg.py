"""
The reference message: r, r', r'', r''' in a ``trajectory_msgs/JointTrajectory``.

Convention (docs/interface.md, "Reference"):

* ``header.stamp`` is the time t_k the reference is for (plant time in lockstep);
  ``joint_names = [joint]`` (default ``'axis'``).
* **Full reference**: two points. ``points[0]`` has ``time_from_start = 0`` and carries
  ``positions = [r]``, ``velocities = [r']``, ``accelerations = [r'']`` at t_k, exactly as
  their names say. ``points[1]`` at ``time_from_start = h`` (the preview horizon, one control
  period by default) carries the same three quantities at t_k + h. The segment between the
  two points is the quintic Hermite polynomial any trajectory consumer builds from them
  (ros2_controllers' joint trajectory controller does the same); r''' at t_k is its third
  derivative at 0, :func:`hermite_jerk`.
  The command node fills ``points[1]`` in one of two ways (``node.preview``): ``'taylor'``
  (default), the third-order expansion of the reference about t_k, so that the Hermite
  segment *is* that cubic and r''' is recovered exactly up to rounding; or ``'sampled'``, the
  reference's own values at t_k + h, whose Hermite r''' has an error O(h^3 r^(6))
  (measured in test/test_lockstep.py).
* **Reference batch** (real time, ``node.batch`` > 1 on the command node): the same
  full points, n + 1 of them at ``time_from_start = i h`` (h = one control period), i =
  0..n: the reference of the next n periods from ``header.stamp``, the last point only
  closing the period before it (r''' of a sample: the acceleration's difference to the
  next point). The controller refuses a batch spaced by anything but its own period, or
  longer than 1000 periods. A two-point full reference is a batch of one. The
  controller applies the sample of the period it is in, counted from the message's arrival
  (:class:`~ehservo_ros.core.reference.ReferenceBatch`).
* **Position-only reference** (what a flight-simulator host sends): one point with only
  ``positions = [r]``; the controller estimates the derivatives
  (:class:`PositionOnlyEstimator`).

No other field is used; ``effort`` stays empty.
"""

from ehservo_ros.core.reference import hermite_jerk, Reference, ReferenceBatch
from ehservo_ros.nodes.cdr import CdrError, encode_trajectory, trajectory_arrays
import numpy as np
from rclpy.serialization import deserialize_message
from trajectory_msgs.msg import JointTrajectory

__all__ = [
    'PREVIEWS',
    'as_message',
    'encode_reference',
    'decode_reference',
    'encode_batch',
    'decode_batch',
    'hermite_jerk',
    'taylor_preview',
    'PositionOnlyEstimator',
]

PREVIEWS = ('taylor', 'sampled')


def as_message(data, raw):
    """Return serialised trajectory ``data`` as it is (``raw``) or as a ``JointTrajectory``."""
    return data if raw else deserialize_message(data, JointTrajectory)


def taylor_preview(ref, h):
    """Return the third-order expansion of ``ref`` at ``t + h`` as ``(r, r', r'')``."""
    r, rd, rdd, rddd = float(ref.r), float(ref.rd), float(ref.rdd), float(ref.rddd)
    return (r + h * (rd + h * (rdd / 2.0 + h * rddd / 6.0)),
            rd + h * (rdd + h * rddd / 2.0),
            rdd + h * rddd)


def encode_reference(stamp_ns, ref, *, joint='axis', horizon_ns=1_000_000, preview=None,
                     position_only=False, raw=False):
    """
    Return a ``JointTrajectory`` carrying ``ref`` for time ``stamp_ns``.

    Parameters
    ----------
    stamp_ns : int
        Time t_k the reference is for [ns].
    ref : Reference
        r, r', r'', r''' at t_k.
    joint : str
        Joint name.
    horizon_ns : int
        Preview horizon h [ns] (time_from_start of the second point).
    preview : tuple, optional
        ``(r, r', r'')`` at t_k + h (the ``'sampled'`` preview); default the Taylor preview.
    position_only : bool
        Send only ``positions = [r]`` (one point).
    raw : bool
        Return the serialised message (``bytes``, what the nodes publish) instead of a
        message object.

    """
    if position_only:
        return as_message(encode_trajectory(stamp_ns, [joint], time_ns=[0],
                                            positions=[float(ref.r)]), raw)
    h = horizon_ns / 1e9
    r1, v1, a1 = taylor_preview(ref, h) if preview is None else preview
    return as_message(encode_trajectory(
        stamp_ns, [joint], time_ns=[0, int(horizon_ns)], positions=[float(ref.r), float(r1)],
        velocities=[float(ref.rd), float(v1)], accelerations=[float(ref.rdd), float(a1)]), raw)


def encode_batch(stamp_ns, r, rd, rdd, *, joint='axis', step_ns=1_000_000, raw=False):
    """
    Return a ``JointTrajectory`` carrying the reference batch ``(r, rd, rdd)`` from ``stamp_ns``.

    Point i (of n + 1 >= 2) is at ``time_from_start = i step_ns``, with ``positions = [r[i]]``,
    ``velocities = [rd[i]]`` and ``accelerations = [rdd[i]]``. ``raw``: the serialised
    message (``bytes``).
    """
    if len(r) < 2 or not len(r) == len(rd) == len(rdd):
        raise ValueError(f'a reference batch needs >= 2 points with r, rd and rdd each (got '
                         f'{len(r)}, {len(rd)}, {len(rdd)})')
    return as_message(encode_trajectory(
        stamp_ns, [joint], time_ns=np.arange(len(r), dtype=np.int64) * int(step_ns),
        positions=r, velocities=rd, accelerations=rdd), raw)


def _arrays(msg, joint):
    """Return ``(stamp_ns, arrays)``: arrays None unless ``msg`` is a trajectory of ``joint``."""
    try:
        t = trajectory_arrays(msg)
    except CdrError:
        return None, None
    return t.stamp_ns, (t if t.joint_names == (joint,) else None)


def decode_batch(msg, joint='axis'):
    """
    Read a full reference (two or more points at a constant spacing) as a batch.

    ``msg`` is a message, its serialised bytes or :class:`~ehservo_ros.nodes.cdr.
    TrajectoryArrays`.

    Returns
    -------
    tuple
        ``(stamp_ns, ReferenceBatch or None)``: None when the message is not a full
        reference of the joint, its points are not evenly spaced from 0, or a value is not
        finite (the caller judges the samples with ``check_reference``). ``stamp_ns`` is
        None when the bytes are not a trajectory at all.

    """
    stamp, t = _arrays(msg, joint)
    if t is None or t.points < 2 or any(
            getattr(t, f).shape[1] != 1 for f in ('positions', 'velocities', 'accelerations')):
        return stamp, None
    step = int(t.time_ns[1])
    r, rd, rdd = t.positions[:, 0], t.velocities[:, 0], t.accelerations[:, 0]
    if step <= 0 or not np.array_equal(t.time_ns, np.arange(t.points) * step) \
            or not np.all(np.isfinite([r, rd, rdd])):
        return stamp, None
    return stamp, ReferenceBatch.from_points(r, rd, rdd, step / 1e9)


def decode_reference(msg, joint='axis'):
    """
    Read a reference: a message object, its serialised bytes or trajectory arrays.

    Returns
    -------
    tuple
        ``(stamp_ns, Reference or None, kind)`` with kind ``'full'`` (r''' from the Hermite
        segment), ``'no_preview'`` (one point with r, r', r''; r''' = 0),
        ``'position'`` (positions only; the Reference holds r and zero derivatives, for an
        estimator to complete) or ``'invalid'`` (wrong joint or array lengths, points not
        alike; Reference None; ``stamp_ns`` None for bytes that are no trajectory).

    """
    stamp, t = _arrays(msg, joint)
    if t is None or not t.points or t.positions.shape[1] != 1:
        return stamp, None, 'invalid'
    r = float(t.positions[0, 0])
    kv, ka = t.velocities.shape[1], t.accelerations.shape[1]
    if kv == ka == 0:
        return stamp, Reference(r, 0.0, 0.0, 0.0), 'position'
    if kv != 1 or ka != 1:
        return stamp, None, 'invalid'
    rd, rdd = float(t.velocities[0, 0]), float(t.accelerations[0, 0])
    if t.points < 2:
        return stamp, Reference(r, rd, rdd, 0.0), 'no_preview'
    h_ns = int(t.time_ns[1] - t.time_ns[0])
    if h_ns <= 0:
        return stamp, None, 'invalid'
    rddd = hermite_jerk(r, rd, rdd, float(t.positions[1, 0]), float(t.velocities[1, 0]),
                        float(t.accelerations[1, 0]), h_ns / 1e9)
    return stamp, Reference(r, rd, rdd, float(rddd)), 'full'


class PositionOnlyEstimator:
    """
    Estimate r', r'', r''' from a stream of reference angles sampled every ``dt``.

    A least-squares cubic through the last ``window`` samples, evaluated at the newest one
    (a Savitzky-Golay differentiator): exact for cubic references, a lag and a gain error for
    fast sines, which is the bandwidth cost of a position-only host (docs/interface.md). A
    longer window rejects more noise and costs more phase.

    Parameters
    ----------
    dt : float
        Sample period [s].
    window : int
        Number of samples fitted (>= 4).

    """

    def __init__(self, dt, window=8):
        if window < 4:
            raise ValueError('PositionOnlyEstimator needs a window of at least 4 samples')
        self.dt = float(dt)
        self.window = int(window)
        tau = (np.arange(self.window) - (self.window - 1)) * self.dt
        vander = np.vander(tau, 4, increasing=True)
        # rows of the pseudo-inverse give the polynomial coefficients c0..c3 at tau = 0
        self._coef = np.linalg.pinv(vander)
        self._fact = np.array([1.0, 1.0, 2.0, 6.0])
        self.reset()

    def reset(self):
        """Forget the history."""
        self._buf = []

    def update(self, r):
        """Add the newest angle ``r`` [rad]; return the estimated :class:`Reference`."""
        self._buf.append(float(r))
        if len(self._buf) > self.window:
            del self._buf[0]
        n = len(self._buf)
        if n < self.window:
            # not enough history yet: hold the angle, derivatives from what is there
            if n == 1:
                return Reference(float(r), 0.0, 0.0, 0.0)
            rd = (self._buf[-1] - self._buf[-2]) / self.dt
            return Reference(float(r), rd, 0.0, 0.0)
        c = self._coef @ np.asarray(self._buf)
        d = c * self._fact
        return Reference(float(r), float(d[1]), float(d[2]), float(d[3]))


def preview_error(frequency, amplitude=0.017453292519943295, horizon=1e-3, samples=200):
    """
    Return the worst relative r''' error of both previews on a sine, ``(taylor, sampled)``.

    The error is ``max |r'''_decoded - r'''| / (A w^3)`` over ``samples`` instants of one
    horizon (``python -m ehservo_ros.nodes.refmsg`` prints a table).
    """
    w = 2.0 * np.pi * frequency
    a = amplitude

    def sine(t):
        return Reference(a * np.sin(w * t), a * w * np.cos(w * t), -a * w * w * np.sin(w * t),
                         -a * w ** 3 * np.cos(w * t))

    h_ns = int(round(horizon * 1e9))
    worst = [0.0, 0.0]
    for k in range(samples):
        t = k * horizon / samples * 7.0
        ref, nxt = sine(t), sine(t + h_ns / 1e9)
        for i, preview in enumerate((None, (nxt.r, nxt.rd, nxt.rdd))):
            _, got, _ = decode_reference(encode_reference(0, ref, horizon_ns=h_ns,
                                                          preview=preview))
            worst[i] = max(worst[i], abs(got.rddd - ref.rddd) / (a * w ** 3))
    return tuple(worst)


if __name__ == '__main__':
    print("1 deg sine, 1 ms preview: worst relative error of the decoded jerk r'''")
    print(f'{"f [Hz]":>8} {"taylor":>10} {"sampled":>10}')
    for f in (1.0, 13.0, 16.0, 25.0, 50.0):
        taylor, sampled = preview_error(f)
        print(f'{f:8g} {taylor:10.3g} {sampled:10.3g}')
