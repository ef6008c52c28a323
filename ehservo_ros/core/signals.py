"""
Reference signals with exact derivatives, and a jerk-limited setpoint shaper.

Every signal is a frozen, validated dataclass (``core/paramspec.py``) with a ``name`` and
``evaluate(t) -> Reference`` for ``t`` a float or a numpy array: ``r, r', r'', r'''`` are
computed in closed form, never by differencing. All angles are in rad, speeds in rad/s
(the seed's 0.001 deg/s ramp is ``Ramp(rate=0.001 * DEG)`` = 1.745e-5 rad/s).

:func:`make_signal` builds a signal from a profile name and a parameter mapping (what the
command node reads from YAML); :data:`SIGNALS` lists the profile names.

:class:`SetpointShaper` turns raw target angles (e.g. from a topic) into a smooth
reference within speed, acceleration and jerk limits.
"""

from dataclasses import dataclass, fields
import math
from typing import Any, ClassVar, Mapping, Optional, Sequence, Union

import numpy as np

from .paramspec import from_mapping, param, ParameterError, validate
from .reference import Reference

#: a time [s] or an array of times
TimeLike = Union[float, np.ndarray]

__all__ = [
    'DEG',
    'Ramp',
    'Sine',
    'Step',
    'Chirp',
    'Multisine',
    'SpeedStairs',
    'Constant',
    'SIGNALS',
    'make_signal',
    'ShaperParams',
    'SetpointShaper',
    'ShapedSetpoints',
    'check_schedule',
]

DEG = math.pi / 180.0
"""One degree in rad: multiply a value in deg (or deg/s) by ``DEG`` to get rad (rad/s)."""

_BIG = 1e6


def _out(t, *values):
    """Return a Reference; floats for a scalar ``t``, arrays of ``t``'s shape otherwise."""
    if np.ndim(t) == 0:
        return Reference(*(float(v) for v in values))
    shape = np.shape(t)
    return Reference(*(np.broadcast_to(np.asarray(v, dtype=float), shape).copy()
                       for v in values))


def _time(t: TimeLike) -> np.ndarray:
    arr = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ParameterError('time t must be finite (got NaN or inf)')
    return arr


def _smooth(s):
    """
    Return the C3 smooth step S(s) = 35 s^4 - 84 s^5 + 70 s^6 - 20 s^7 and its derivatives.

    ``s`` is clipped to [0, 1]; S and its first three derivatives are 0 at s = 0 and
    S = 1, S' = S'' = S''' = 0 at s = 1. Also returns the integral I(s) of S from 0.
    """
    s = np.clip(s, 0.0, 1.0)
    s2 = s * s
    s3 = s2 * s
    s4 = s3 * s
    w = s4 * (35.0 - 84.0 * s + 70.0 * s2 - 20.0 * s3)
    w1 = 140.0 * s3 * (1.0 - s) ** 3
    w2 = 420.0 * s2 * (1.0 - s) ** 2 * (1.0 - 2.0 * s)
    w3 = 840.0 * s * (1.0 - s) * (1.0 - 5.0 * s + 5.0 * s2)
    integral = s4 * s * (7.0 - 14.0 * s + 10.0 * s2 - 2.5 * s3)
    return w, w1, w2, w3, integral


class _Signal:
    """Common behaviour: validation on construction."""

    name: ClassVar[str] = ''
    required: ClassVar[tuple] = ()

    def __post_init__(self):
        validate(self)


@dataclass(frozen=True)
class Constant(_Signal):
    """A constant angle: r = value, all derivatives 0."""

    name: ClassVar[str] = 'constant'
    required: ClassVar[tuple] = ('value',)

    value: float = param(0.0, 'constant reference angle', 'rad', low=-_BIG, high=_BIG)

    def evaluate(self, t: TimeLike) -> Reference:
        """Return the reference at time(s) ``t`` [s]."""
        t = _time(t)
        return _out(t, self.value, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Ramp(_Signal):
    """
    A constant-speed ramp: r = offset + rate (t - start) for t >= start, offset before.

    Default: the seed's low-speed experiment, 0.001 deg/s = 1.745e-5 rad/s. The speed jumps
    at ``start`` (r'' is a Dirac there, reported as 0); start the plant at rest on it.
    """

    name: ClassVar[str] = 'ramp'
    required: ClassVar[tuple] = ('rate',)

    rate: float = param(0.001 * DEG, 'ramp speed (0.001 deg/s = 1.745e-5 rad/s)', 'rad/s',
                        low=-1e3, high=1e3)
    start: float = param(0.0, 'time the ramp starts', 's', low=-_BIG, high=_BIG)
    offset: float = param(0.0, 'angle before the start', 'rad', low=-_BIG, high=_BIG)

    def evaluate(self, t: TimeLike) -> Reference:
        """Return the reference at time(s) ``t`` [s]."""
        t = _time(t)
        on = t >= self.start
        r = self.offset + np.where(on, self.rate * (t - self.start), 0.0)
        return _out(t, r, np.where(on, self.rate, 0.0), 0.0, 0.0)


@dataclass(frozen=True)
class Sine(_Signal):
    """
    A sine r = offset + A w(t) sin(2 pi f t + phase), with an optional fade-in envelope w.

    ``fade_in`` is a number of periods over which the amplitude rises smoothly from 0 to A
    (the C3 smooth step, so r, r', r'', r''' are continuous at t = 0 for any phase).
    The default 0 means no fade-in: metrics on the settled part see a clean sine. For
    t < 0 the envelope is 0 when ``fade_in`` > 0. Default amplitude 1 deg at 13 Hz (seed).
    """

    name: ClassVar[str] = 'sine'
    required: ClassVar[tuple] = ('amplitude', 'frequency')

    amplitude: float = param(1.0 * DEG, 'sine amplitude', 'rad', low=0.0, high=_BIG)
    frequency: float = param(13.0, 'sine frequency', 'Hz', low=0.0, high=1e4, low_open=True)
    offset: float = param(0.0, 'mean angle', 'rad', low=-_BIG, high=_BIG)
    phase: float = param(0.0, 'phase at t = 0', 'rad', low=-_BIG, high=_BIG)
    fade_in: float = param(0.0, 'amplitude fade-in length in periods (0: none)', 'periods',
                           low=0.0, high=1e6)

    def evaluate(self, t: TimeLike) -> Reference:
        """Return the reference at time(s) ``t`` [s]."""
        t = _time(t)
        w = 2.0 * math.pi * self.frequency
        arg = w * t + self.phase
        sn, cs = np.sin(arg), np.cos(arg)
        a = self.amplitude
        # derivatives of sin(arg): s, w c, -w^2 s, -w^3 c
        d = (sn, w * cs, -w * w * sn, -w ** 3 * cs)
        if self.fade_in <= 0.0:
            return _out(t, self.offset + a * d[0], a * d[1], a * d[2], a * d[3])
        tf = self.fade_in / self.frequency
        e0, e1, e2, e3, _ = _smooth(t / tf)
        e = (e0, e1 / tf, e2 / tf ** 2, e3 / tf ** 3)
        # Leibniz rule for (e * sin)^(n)
        r0 = e[0] * d[0]
        r1 = e[1] * d[0] + e[0] * d[1]
        r2 = e[2] * d[0] + 2.0 * e[1] * d[1] + e[0] * d[2]
        r3 = e[3] * d[0] + 3.0 * e[2] * d[1] + 3.0 * e[1] * d[2] + e[0] * d[3]
        return _out(t, self.offset + a * r0, a * r1, a * r2, a * r3)


@dataclass(frozen=True)
class Step(_Signal):
    """
    A step r = offset + amplitude for t >= time, offset before; derivatives are 0.

    A raw step asks for infinite speed: feed its target through :class:`SetpointShaper`
    for a reference the SMC (which uses r''') and the actuator can follow.
    """

    name: ClassVar[str] = 'step'
    required: ClassVar[tuple] = ('amplitude',)

    amplitude: float = param(1.0 * DEG, 'step height', 'rad', low=-_BIG, high=_BIG)
    time: float = param(0.0, 'time of the step', 's', low=-_BIG, high=_BIG)
    offset: float = param(0.0, 'angle before the step', 'rad', low=-_BIG, high=_BIG)

    def evaluate(self, t: TimeLike) -> Reference:
        """Return the reference at time(s) ``t`` [s]."""
        t = _time(t)
        r = self.offset + np.where(t >= self.time, self.amplitude, 0.0)
        return _out(t, r, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Chirp(_Signal):
    """
    A swept sine r = offset + A sin(psi(t)) from f0 at t = 0 to f1 at t = duration.

    ``method='linear'``: f(t) = f0 + (f1 - f0) t / duration; ``'log'``: f(t) = f0 (f1/f0)^(t /
    duration) (needs f0, f1 > 0). Outside [0, duration] the frequency is held (f0 before,
    f1 after), so r and r' are continuous everywhere and r'', r''' are finite.
    """

    name: ClassVar[str] = 'chirp'
    required: ClassVar[tuple] = ('amplitude', 'f0', 'f1', 'duration')

    amplitude: float = param(1.0 * DEG, 'chirp amplitude', 'rad', low=0.0, high=_BIG)
    f0: float = param(1.0, 'start frequency', 'Hz', low=0.0, high=1e4)
    f1: float = param(30.0, 'end frequency', 'Hz', low=0.0, high=1e4)
    duration: float = param(10.0, 'sweep duration', 's', low=0.0, high=_BIG, low_open=True)
    method: str = param('linear', 'frequency law', choices=('linear', 'log'))
    offset: float = param(0.0, 'mean angle', 'rad', low=-_BIG, high=_BIG)
    phase: float = param(0.0, 'phase at t = 0', 'rad', low=-_BIG, high=_BIG)

    def check(self, prefix: str = '') -> None:
        """Refuse a log sweep through 0 Hz."""
        if self.method == 'log' and (self.f0 <= 0.0 or self.f1 <= 0.0):
            raise ParameterError(
                f'parameter {prefix}f0/{prefix}f1 = {self.f0!r}/{self.f1!r}: a log chirp '
                'needs f0 > 0 and f1 > 0')

    def _psi(self, t):
        """Return the phase psi and its first three derivatives."""
        two_pi = 2.0 * math.pi
        dur, f0, f1 = self.duration, self.f0, self.f1
        tc = np.clip(t, 0.0, dur)
        if self.method == 'linear' or f0 == f1:
            k = (f1 - f0) / dur
            p_in = two_pi * (f0 * tc + 0.5 * k * tc * tc)
            f_in = f0 + k * tc
            df = np.full_like(tc, k)
            ddf = np.zeros_like(tc)
        else:
            lk = math.log(f1 / f0) / dur
            p_in = two_pi * f0 * np.expm1(lk * tc) / lk
            f_in = f0 * np.exp(lk * tc)
            df = lk * f_in
            ddf = lk * lk * f_in
        inside = (t >= 0.0) & (t <= dur)
        # frequency held outside the sweep: psi continues linearly
        psi = p_in + two_pi * f_in * (t - tc)
        return (psi + self.phase, two_pi * f_in, np.where(inside, two_pi * df, 0.0),
                np.where(inside, two_pi * ddf, 0.0))

    def evaluate(self, t: TimeLike) -> Reference:
        """Return the reference at time(s) ``t`` [s]."""
        t = _time(t)
        p0, p1, p2, p3 = self._psi(np.atleast_1d(t))
        sn, cs, a = np.sin(p0), np.cos(p0), self.amplitude
        r1 = a * cs * p1
        r2 = a * (-sn * p1 * p1 + cs * p2)
        r3 = a * (-cs * p1 ** 3 - 3.0 * sn * p1 * p2 + cs * p3)
        vals = [self.offset + a * sn, r1, r2, r3]
        if np.ndim(t) == 0:
            vals = [v[0] for v in vals]
        return _out(t, *vals)


@dataclass(frozen=True)
class Multisine(_Signal):
    """
    A sum of sines r = offset + sum_k A_k sin(2 pi f_k t + phi_k).

    ``phases`` may be empty (all 0) or have one entry per frequency.
    """

    name: ClassVar[str] = 'multisine'
    required: ClassVar[tuple] = ('amplitudes', 'frequencies')

    amplitudes: tuple = param((1.0 * DEG,), 'amplitude of each component', 'rad',
                              low=0.0, high=_BIG)
    frequencies: tuple = param((13.0,), 'frequency of each component', 'Hz',
                               low=0.0, high=1e4, low_open=True)
    phases: tuple = param((), 'phase of each component (empty: all 0)', 'rad',
                          low=-_BIG, high=_BIG)
    offset: float = param(0.0, 'mean angle', 'rad', low=-_BIG, high=_BIG)

    def check(self, prefix: str = '') -> None:
        """Refuse mismatched component lists."""
        n = len(self.frequencies)
        if n == 0 or len(self.amplitudes) != n or len(self.phases) not in (0, n):
            raise ParameterError(
                f'parameters {prefix}amplitudes/{prefix}frequencies/{prefix}phases have '
                f'lengths {len(self.amplitudes)}/{n}/{len(self.phases)}: allowed one '
                'amplitude per frequency (at least one), phases empty or one per frequency')

    def evaluate(self, t: TimeLike) -> Reference:
        """Return the reference at time(s) ``t`` [s]."""
        t = _time(t)
        tt = t[..., None]
        w = 2.0 * math.pi * np.asarray(self.frequencies)
        a = np.asarray(self.amplitudes)
        ph = np.asarray(self.phases) if self.phases else np.zeros_like(w)
        arg = w * tt + ph
        sn, cs = np.sin(arg), np.cos(arg)
        return _out(t, self.offset + np.sum(a * sn, -1), np.sum(a * w * cs, -1),
                    -np.sum(a * w ** 2 * sn, -1), -np.sum(a * w ** 3 * cs, -1))


@dataclass(frozen=True)
class SpeedStairs(_Signal):
    """
    Constant-speed stairs for friction experiments: piecewise-constant speed.

    Starting at rest at ``start``, the speed moves to ``speeds[0]`` over ``transition``
    seconds, holds it for ``dwell`` seconds, moves to ``speeds[1]``, and so on; after the
    last dwell it returns to rest over one more transition (``end_at_rest``) or holds the
    last speed. Transitions are the C3 smooth step of the speed, so r'' and r''' are
    continuous and bounded: the peak acceleration of a change dv is 2.1875 |dv| / transition.
    """

    name: ClassVar[str] = 'speed_stairs'
    required: ClassVar[tuple] = ('speeds', 'dwell')

    speeds: tuple = param((0.01, 0.02), 'speed of each stair', 'rad/s', low=-1e3, high=1e3)
    dwell: float = param(2.0, 'time at each constant speed', 's', low=0.0, high=_BIG,
                         low_open=True)
    transition: float = param(0.2, 'time of each speed change', 's', low=0.0, high=_BIG,
                              low_open=True)
    start: float = param(0.0, 'time the first transition starts', 's', low=-_BIG, high=_BIG)
    offset: float = param(0.0, 'angle at rest before the start', 'rad', low=-_BIG, high=_BIG)
    end_at_rest: bool = param(True, 'return to rest after the last stair')

    def check(self, prefix: str = '') -> None:
        """Refuse an empty list of speeds."""
        if len(self.speeds) == 0:
            raise ParameterError(f'parameter {prefix}speeds = () must hold at least one speed')

    def _segments(self):
        """Return arrays (t_start, duration, v_from, v_to, angle_at_start) of the segments."""
        levels = [0.0, *self.speeds] + ([0.0] if self.end_at_rest else [])
        rows = []
        t, ang = self.start, self.offset
        for i in range(1, len(levels)):
            a, b = levels[i - 1], levels[i]
            rows.append((t, self.transition, a, b, ang))
            ang += self.transition * 0.5 * (a + b)
            t += self.transition
            if i < len(self.speeds) + 1:
                rows.append((t, self.dwell, b, b, ang))
                ang += self.dwell * b
                t += self.dwell
        # rest (or the last speed) forever
        rows.append((t, 1.0, levels[-1], levels[-1], ang))
        return tuple(np.array(c, dtype=float) for c in zip(*rows))

    def evaluate(self, t: TimeLike) -> Reference:
        """Return the reference at time(s) ``t`` [s]."""
        t = _time(t)
        t0, dur, va, vb, ang = self._segments()
        k = np.clip(np.searchsorted(t0, t, side='right') - 1, 0, len(t0) - 1)
        before = t < t0[0]
        t0, dur, va, vb, ang = t0[k], dur[k], va[k], vb[k], ang[k]
        s = (t - t0) / dur
        w, w1, w2, _, integral = _smooth(s)
        dv = vb - va
        r = ang + va * (t - t0) + dv * dur * integral
        v = va + dv * w
        a = dv * w1 / dur
        j = dv * w2 / dur ** 2
        r = np.where(before, self.offset, r)
        return _out(t, r, np.where(before, 0.0, v), np.where(before, 0.0, a),
                    np.where(before, 0.0, j))


_CLASSES = (Ramp, Sine, Step, Chirp, Multisine, SpeedStairs, Constant)
SIGNALS = tuple(c.name for c in _CLASSES)
"""Profile names accepted by :func:`make_signal`."""


def make_signal(profile: str, params: Optional[Mapping[str, Any]] = None) -> Any:
    """
    Build a signal from a profile name and a parameter mapping (e.g. read from YAML).

    Parameters
    ----------
    profile : str
        One of :data:`SIGNALS`.
    params : dict, optional
        Parameter values; the profile's main parameters (``required``) must be given.

    Raises
    ------
    ParameterError
        Unknown profile, unknown or missing parameter, or a value out of range.

    """
    by_name = {c.name: c for c in _CLASSES}
    if profile not in by_name:
        raise ParameterError(
            f"parameter 'profile' = {profile!r} is not allowed: one of "
            + ', '.join(repr(n) for n in SIGNALS))
    cls = by_name[profile]
    params = dict(params or {})
    missing = [n for n in cls.required if n not in params]
    if missing:
        raise ParameterError(
            f'profile {profile!r} needs parameter {missing[0]!r}; its parameters: '
            + ', '.join(f.name for f in fields(cls)))
    return from_mapping(cls, params, prefix=f'{profile}.')


@dataclass(frozen=True)
class ShaperParams:
    """Limits and period of :class:`SetpointShaper`."""

    max_speed: float = param(1.0, 'speed limit of the shaped reference', 'rad/s',
                             low=0.0, high=1e6, low_open=True)
    max_accel: float = param(20.0, 'acceleration limit of the shaped reference', 'rad/s^2',
                             low=0.0, high=1e9, low_open=True)
    max_jerk: float = param(1000.0, 'jerk limit of the shaped reference', 'rad/s^3',
                            low=0.0, high=1e12, low_open=True)
    dt: float = param(1e-3, 'period of step()', 's', low=0.0, high=10.0, low_open=True)


def _advance(p, v, a, j, t):
    """Integrate a constant jerk ``j`` over ``t`` seconds."""
    return (p + t * (v + t * (0.5 * a + t * j / 6.0)), v + t * (a + 0.5 * j * t), a + j * t)


def _release_gain(a, jmax, dt):
    """Return the speed gained while a >= 0 is brought to 0 in steps of jerk -J (last partial)."""
    n = math.floor(a / (jmax * dt))
    return n * a * dt - 0.5 * jmax * dt * dt * n * n + 0.5 * (a - n * jmax * dt) * dt


def _peak_up(p, v, a, amax, jmax, dt):
    """
    Return the highest position reached when upward motion is stopped as fast as possible.

    The stop brings speed and acceleration to 0 together (jerk -J, hold -A if needed,
    jerk +J); a state that is already braking too hard for that (a < 0, v <= a^2 / 2J)
    releases the acceleration at +J and reaches v = 0 first. When the stop holds -A, its
    first phase is taken as the controller can run it: whole steps of jerk -J from a step
    boundary, then one step that ends exactly at -A (a continuous profile would reach -A
    mid-step, which a piecewise-constant jerk cannot follow).
    """
    if v < 0.0:
        if a <= 0.0 or v + a * a / (2.0 * jmax) <= 0.0:
            return p
        t0 = (a - math.sqrt(max(a * a + 2.0 * jmax * v, 0.0))) / jmax
        p, v, a = _advance(p, v, a, -jmax, t0)
        v = 0.0
    if a < 0.0 and v <= a * a / (2.0 * jmax):
        t = (-a - math.sqrt(max(a * a - 2.0 * jmax * v, 0.0))) / jmax
        return _advance(p, v, a, jmax, t)[0]
    ap = math.sqrt(jmax * v + 0.5 * a * a)
    if ap <= amax:
        p, v, a = _advance(p, v, a, -jmax, max(0.0, (a + ap) / jmax))
        return _advance(p, v, -ap, jmax, ap / jmax)[0]
    n = math.floor(max(0.0, (a + amax) / (jmax * dt)))
    # n whole steps at -J: closed form of _advance with t = n dt
    p, v, a = _advance(p, v, a, -jmax, n * dt)
    p, v, a = _advance(p, v, a, (-amax - a) / dt, dt)
    if v <= amax * amax / (2.0 * jmax):
        # braking reached -A late enough that the release alone stops the motion
        return _peak_up(p, v, -amax, amax, jmax, dt) if v > 0.0 else p
    t2 = (v - amax * amax / (2.0 * jmax)) / amax
    p, v, a = _advance(p, v, -amax, 0.0, t2)
    return _advance(p, v, -amax, jmax, amax / jmax)[0]


def _bisect(pred, lo, hi, iters):
    """Halve ``[lo, hi]`` ``iters`` times around the point where pred turns false; return it."""
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if pred(mid):
            lo = mid
        else:
            hi = mid
    return lo, hi


def _largest(pred, lo, hi, iters=48):
    """Return the largest j in [lo, hi] with pred(j) (pred true below, false above), or lo."""
    if pred(hi):
        return hi
    if not pred(lo):
        return lo
    return _bisect(pred, lo, hi, iters)[0]


def _smallest(pred, lo, hi, iters=48):
    """Return the smallest j in [lo, hi] with pred(j) (false below, true above), or hi."""
    if pred(lo):
        return lo
    if not pred(hi):
        return hi
    return _bisect(lambda j: not pred(j), lo, hi, iters)[1]


class SetpointShaper:
    """
    Jerk-limited discrete-time setpoint shaper: raw target angles to a smooth reference.

    Each :meth:`step` applies one constant jerk for ``dt`` (so r, r', r'' are exact for
    the piecewise-constant jerk ``rddd`` reported), chosen as the largest jerk toward the
    target such that, from the next state,

    * |r'| <= max_speed holds within the step and can still be kept (the speed gained
      while r'' is brought back to 0 in steps of jerk J is counted),
    * |r''| <= max_accel and |r'''| <= max_jerk hold,
    * the fastest jerk-limited stop (r' and r'' to 0 together; its first phase as whole
      steps, plus a slack for its last step ending on a step boundary) ends at or before
      the target: the reference does not overshoot unless a new target lies inside the
      stopping distance of the motion in progress (then it stops as fast as the limits
      allow and comes back).

    The jerk is found by bisection (48 halvings of closed-form stop computations, only
    while a constraint is active), cheap enough for a 1 kHz node. Near the
    end the reference may move back by up to about J dt^3 before landing (it never passes
    the target); the stop is then within a few steps of the time-optimal S-curve.

    Landing: when |r''| <= J dt, |r'| <= A dt, |target - r| <= V dt and the step that
    nulls r'' ends within J dt^3 of the target with |r'| <= J dt^2, the state is set
    exactly to (target, 0, 0), so the final value is reached exactly and the differences
    of r, r', r'' over that step stay within the limits. A new target may be set at any
    time.

    Parameters
    ----------
    max_speed, max_accel, max_jerk : float
        Limits [rad/s, rad/s^2, rad/s^3].
    dt : float
        Period of :meth:`step` [s].

    """

    def __init__(self, max_speed: float = 1.0, max_accel: float = 20.0,
                 max_jerk: float = 1000.0, dt: float = 1e-3):
        self.params = validate(ShaperParams(max_speed=max_speed, max_accel=max_accel,
                                            max_jerk=max_jerk, dt=dt))
        self.reset(0.0)

    @classmethod
    def from_params(cls, params: Any) -> 'SetpointShaper':
        """Build a shaper from a :class:`ShaperParams` (e.g. ``from_mapping`` of YAML)."""
        return cls(params.max_speed, params.max_accel, params.max_jerk, params.dt)

    def reset(self, r0: float = 0.0) -> None:
        """Put the reference at rest at ``r0`` [rad], with the target there too."""
        r0 = self._finite('r0', r0)
        self.p, self.v, self.a = r0, 0.0, 0.0
        self.target = r0

    @staticmethod
    def _finite(name, value):
        try:
            x = float(value)
        except (TypeError, ValueError):
            raise ParameterError(f'parameter {name!r} = {value!r} is not a number') from None
        if not math.isfinite(x):
            raise ParameterError(f'parameter {name!r} = {value!r} is out of range: allowed '
                                 'a finite number')
        return x

    def set_target(self, angle: float) -> None:
        """Set a new target angle [rad] (any finite value); motion continues from here."""
        self.target = self._finite('target', angle)

    def resync(self, angle: float, speed: float = 0.0) -> None:
        """
        Restart the motion from the axis: at ``angle`` [rad], ``speed`` [rad/s], no acceleration.

        The target stays; the speed is clipped to ``max_speed``. The reference governor's
        re-plan after a stall (:mod:`ehservo_ros.core.governor`): the move goes on from where
        the axis is, inside the limits, instead of from where the wall clock took it.
        """
        angle = self._finite('angle', angle)
        vmax = self.params.max_speed
        speed = min(max(self._finite('speed', speed), -vmax), vmax)
        self.p, self.v, self.a = angle, speed, 0.0

    @property
    def settled(self) -> bool:
        """Whether the reference rests at the target."""
        return self.p == self.target and self.v == 0.0 and self.a == 0.0

    def state(self) -> Reference:
        """Return the current reference (the last :meth:`step` result, jerk 0)."""
        return Reference(self.p, self.v, self.a, 0.0)

    def step(self) -> Reference:
        """Advance ``dt`` and return the new :class:`Reference` (rddd: the jerk applied)."""
        par = self.params
        vmax, amax, jmax, dt = par.max_speed, par.max_accel, par.max_jerk, par.dt
        p, v, a, target = self.p, self.v, self.a, self.target
        if self.settled:
            return Reference(p, 0.0, 0.0, 0.0)
        if abs(a) <= jmax * dt:
            # landing: null the acceleration in one step; if that ends within one step's
            # worth of jerk of the target at rest, finish there exactly
            j = -a / dt
            p1, v1, _ = _advance(p, v, a, j, dt)
            # the jump must stay within one step of the limits, from the current state
            # (differences of r, r', r'') and from the constant-jerk step (smoothness)
            if (abs(target - p1) <= max(jmax * dt ** 3, 4e-16 * abs(target))
                    and abs(v1) <= jmax * dt * dt
                    and abs(target - p) <= vmax * dt and abs(v) <= amax * dt):
                self.p, self.v, self.a = target, 0.0, 0.0
                return Reference(target, 0.0, 0.0, j)
        lo = max(-jmax, (-amax - a) / dt)
        hi = min(jmax, (amax - a) / dt)
        if lo > hi:
            lo = hi = min(max(-a / dt, -jmax), jmax)

        def nxt(j):
            return _advance(p, v, a, j, dt)

        def v_up(j):
            _, v1, a1 = nxt(j)
            top = v1 + _release_gain(a1, jmax, dt) if a1 > 0.0 else v1
            if a > 0.0 > a1:
                top = max(top, v - a * a / (2.0 * j))
            return top <= vmax

        def v_dn(j):
            _, v1, a1 = nxt(j)
            bot = v1 - _release_gain(-a1, jmax, dt) if a1 < 0.0 else v1
            if a < 0.0 < a1:
                bot = min(bot, v - a * a / (2.0 * j))
            return bot >= -vmax

        hi_s = _largest(v_up, lo, hi)
        lo_s = _smallest(v_dn, lo, hi)
        if lo_s <= hi_s:
            lo, hi = lo_s, hi_s
        # the last step of a stop ends at a step boundary, not when the continuous profile
        # does: it may carry the motion up to 0.5 min(A, J dt) dt^2 further (less when slow)
        slack = min(0.5 * min(amax, jmax * dt) * dt * dt, abs(v) * dt)

        def up_ok(j):
            p1, v1, a1 = nxt(j)
            return _peak_up(p1, v1, a1, amax, jmax, dt) + min(slack, abs(v1) * dt) <= target

        def dn_ok(j):
            p1, v1, a1 = nxt(j)
            return -_peak_up(-p1, -v1, -a1, amax, jmax, dt) - min(slack, abs(v1) * dt) \
                >= target

        if target >= p:
            j = _largest(up_ok, lo, hi)
        else:
            j = _smallest(dn_ok, lo, hi)
        p1, v1, a1 = nxt(j)
        self.p, self.v, self.a = p1, v1, a1
        return Reference(p1, v1, a1, j)


def check_schedule(targets: Sequence[float], times: Sequence[float]) -> None:
    """Refuse a setpoint schedule that is not one ascending time per target."""
    if len(targets) != len(times) or list(times) != sorted(times):
        raise ParameterError(f"parameter 'times' = {list(times)!r} is not allowed: one "
                             'ascending time per target')


class ShapedSetpoints:
    """
    A sequence of setpoints shaped by :class:`SetpointShaper`, as a signal (``evaluate``).

    The offline form of ``command_node`` with ``profile: setpoint`` and ``ehservo setpoint``
    calls: target ``targets[i]`` is set at time ``times[i]``, and the reference of step k is
    the shaper's k-th :meth:`SetpointShaper.step` (the command node steps its shaper once per
    published reference). ``evaluate(t)`` returns the reference of step ``round(t / dt)``.

    Parameters
    ----------
    targets, times : sequence of float
        Target angles [rad] and the times they are set [s] (ascending).
    duration : float
        Length of the precomputed reference [s].
    params : ShaperParams, optional
        Limits and period (default: those of config/command.yaml).
    initial : float
        Angle at rest at t = 0 [rad].

    """

    name = 'setpoints'

    def __init__(self, targets: Sequence[float], times: Sequence[float], duration: float, *,
                 params: Optional[ShaperParams] = None, initial: float = 0.0) -> None:
        params = ShaperParams() if params is None else validate(params)
        check_schedule(targets, times)
        self.dt = params.dt
        shaper = SetpointShaper.from_params(params)
        shaper.reset(initial)
        n = int(round(duration / self.dt)) + 1
        out = np.empty((4, n))
        i = 0
        for k in range(n):
            while i < len(times) and times[i] <= k * self.dt + 1e-12:
                shaper.set_target(targets[i])
                i += 1
            ref = shaper.step()
            out[:, k] = (ref.r, ref.rd, ref.rdd, ref.rddd)
        self._ref = out

    def evaluate(self, t: TimeLike) -> Reference:
        """Return the :class:`Reference` of the step at ``t`` [s] (held after the end)."""
        t = _time(t)
        k = np.clip(np.rint(t / self.dt).astype(np.int64), 0, self._ref.shape[1] - 1)
        return _out(t, *self._ref[:, k])
