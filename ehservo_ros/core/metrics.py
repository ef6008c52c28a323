"""
Tracking metrics of the project (definitions: ``shared/reference-plant.md`` sec. 6).

Sine tracking (least-squares sine fit over whole periods, amplitude and phase error,
"double ten" and the double-ten bandwidth search), ramp metrics (MSE, MAE, RMSE, MAPE with
their unit), step metrics (rise time, overshoot, settling time) and creep detection for
low-speed runs. Results are frozen dataclasses, never tuples.

Where a metric takes several signals, arrays are indexed ``(signal, time)`` (the
python-control convention): ``out`` of shape ``(N, T)`` against ``t`` of shape ``(T,)``
gives result fields that are arrays of shape ``(N,)``.
"""

from dataclasses import dataclass, replace
import math
from typing import Any, Callable, Optional

import numpy as np

from .paramspec import ParameterError

__all__ = [
    'SineFit',
    'sine_fit',
    'SineTracking',
    'tracking_error_at',
    'double_ten',
    'BandwidthRow',
    'Bandwidth',
    'double_ten_bandwidth',
    'RampMetrics',
    'ramp_metrics',
    'StepMetrics',
    'step_metrics',
    'CreepMetrics',
    'creep_metrics',
]

_UNITS = {'rad': 1.0, 'deg': 180.0 / math.pi}


def _scalar(x):
    """Return a Python float for a 0-d value, the array otherwise."""
    x = np.asarray(x)
    return float(x) if x.ndim == 0 else x


def _check_time(t, name='t', min_len=2):
    t = np.asarray(t, dtype=float)
    if t.ndim != 1:
        raise ValueError(f'{name} must be 1-D (time), got shape {t.shape}')
    if t.size < min_len:
        raise ValueError(f'{name} has {t.size} samples: at least {min_len} needed')
    if not np.all(np.isfinite(t)):
        raise ValueError(f'{name} holds NaN or inf')
    if np.any(np.diff(t) <= 0.0):
        raise ValueError(f'{name} must be strictly increasing')
    return t


def _check_signal(y, t, name):
    y = np.asarray(y, dtype=float)
    if y.ndim not in (1, 2) or y.shape[-1] != t.size:
        raise ValueError(
            f'{name} must have shape (T,) or (N, T) with T = {t.size} (len of t), '
            f'got {y.shape}')
    if not np.all(np.isfinite(y)):
        raise ValueError(f'{name} holds NaN or inf')
    return y


def _check_positive(value, name):
    if not (isinstance(value, (int, float, np.floating, np.integer))
            and math.isfinite(value) and value > 0):
        raise ParameterError(f'parameter {name!r} = {value!r} is out of range: allowed '
                             'finite, 0 < value')
    return float(value)


@dataclass(frozen=True)
class SineFit:
    """
    Least-squares fit ``y = amplitude sin(2 pi f t + phase_rad) + offset``.

    Attributes
    ----------
    amplitude : float or numpy.ndarray
        Fitted amplitude (unit of ``y``), >= 0.
    phase_rad : float or numpy.ndarray
        Phase at t = 0 [rad], in (-pi, pi].
    offset : float or numpy.ndarray
        Fitted mean.
    residual_rms : float or numpy.ndarray
        RMS of the fit residual (distortion and noise).
    periods : int
        Number of whole periods fitted.
    t_start, t_end : float
        First and last sample time used [s].

    """

    amplitude: Any
    phase_rad: Any
    offset: Any
    residual_rms: Any
    periods: int
    t_start: float
    t_end: float


def _whole_periods(t, frequency):
    """Return the index slice of the last whole number of periods in ``t``."""
    dt = float(np.median(np.diff(t)))
    if frequency * dt * 2.0 >= 1.0:
        raise ValueError(f'sampling step {dt:g} s is too coarse for {frequency:g} Hz '
                         '(need more than 2 samples per period)')
    span = t[-1] - t[0] + dt
    periods = int(math.floor(span * frequency * (1.0 + 1e-12) + 1e-9))
    if periods < 1:
        raise ValueError(f'{span:g} s of data is too short for a whole period at '
                         f'{frequency:g} Hz ({1.0 / frequency:g} s)')
    # samples inside [t_end + dt - periods/f, t_end]: exactly `periods` periods of samples
    first = t[-1] + dt - periods / frequency - 0.5 * dt
    start = int(np.searchsorted(t, first, side='left'))
    return slice(start, t.size), periods


def sine_fit(t: np.ndarray, y: np.ndarray, frequency: float) -> 'SineFit':
    """
    Fit ``a sin(w t) + b cos(w t) + c`` at ``frequency`` over whole periods of ``y``.

    The fit uses the last whole number of periods in the data (the most settled part);
    ``y`` may be ``(T,)`` or ``(N, T)``.

    Parameters
    ----------
    t : array_like, shape (T,)
        Sample times [s], strictly increasing, uniformly sampled.
    y : array_like, shape (T,) or (N, T)
        Signal(s).
    frequency : float
        Fit frequency [Hz].

    Raises
    ------
    ValueError
        NaN/inf in the data, mismatched shapes, or less than one whole period.

    """
    frequency = _check_positive(frequency, 'frequency')
    t = _check_time(t, min_len=3)
    y = _check_signal(y, t, 'y')
    sl, periods = _whole_periods(t, frequency)
    ts, ys = t[sl], y[..., sl]
    w = 2.0 * math.pi * frequency
    design = np.column_stack([np.sin(w * ts), np.cos(w * ts), np.ones_like(ts)])
    coef, *_ = np.linalg.lstsq(design, ys.T, rcond=None)
    a, b, c = coef[0], coef[1], coef[2]
    resid = ys.T - design @ coef
    # seed-free identity: a sin + b cos = A sin(w t + phi), A cos phi = a, A sin phi = b
    return SineFit(amplitude=_scalar(np.hypot(a, b)), phase_rad=_scalar(np.arctan2(b, a)),
                   offset=_scalar(c), residual_rms=_scalar(np.sqrt(np.mean(resid ** 2, 0))),
                   periods=periods, t_start=float(ts[0]), t_end=float(ts[-1]))


@dataclass(frozen=True)
class SineTracking:
    """
    Sine tracking error at the excitation frequency (reference-plant.md sec. 6).

    Attributes
    ----------
    amplitude_error_pct : float or numpy.ndarray
        ``100 (A_out / A_ref - 1)`` [%].
    phase_error_deg : float or numpy.ndarray
        ``phase(out) - phase(ref)`` [deg], wrapped to (-180, 180]; a lag is negative.
    frequency_hz : float
        Excitation frequency.
    ref_fit, out_fit : SineFit
        The two fits, over the same samples.

    """

    amplitude_error_pct: Any
    phase_error_deg: Any
    frequency_hz: float
    ref_fit: SineFit
    out_fit: SineFit


def _wrap_deg(d):
    """Wrap degrees to (-180, 180]."""
    return 180.0 - np.mod(180.0 - d, 360.0)


def tracking_error_at(t: np.ndarray, ref: np.ndarray, out: np.ndarray, frequency: float, *,
                      settle_time: Optional[float] = None, settle_periods: float = 5.0
                      ) -> 'SineTracking':
    """
    Return the amplitude and phase error of ``out`` against ``ref`` at ``frequency``.

    "Settled" means: the samples from ``t[0] + settle_time`` on when ``settle_time`` is
    given, else from ``t[0] + settle_periods / frequency`` on (default: drop the first 5
    periods). Of the settled part, the last whole number of periods is fitted
    (:func:`sine_fit`), the same samples for ``ref`` and ``out``.

    Parameters
    ----------
    t : array_like, shape (T,)
        Sample times [s].
    ref : array_like, shape (T,) or (N, T)
        Reference angle.
    out : array_like, shape (T,) or (N, T)
        Output angle (same unit as ``ref``).
    frequency : float
        Excitation frequency [Hz].
    settle_time : float, optional
        Time to drop at the start [s].
    settle_periods : float
        Periods to drop at the start when ``settle_time`` is None.

    """
    frequency = _check_positive(frequency, 'frequency')
    t = _check_time(t, min_len=3)
    ref = _check_signal(ref, t, 'ref')
    out = _check_signal(out, t, 'out')
    if settle_time is None:
        if not (math.isfinite(settle_periods) and settle_periods >= 0):
            raise ParameterError(f'parameter {"settle_periods"!r} = {settle_periods!r} is out '
                                 'of range: allowed finite, 0 <= value')
        settle_time = settle_periods / frequency
    elif not (math.isfinite(settle_time) and settle_time >= 0):
        raise ParameterError(f'parameter {"settle_time"!r} = {settle_time!r} is out of range: '
                             'allowed finite, 0 <= value')
    keep = t >= t[0] + settle_time - 1e-12
    if np.count_nonzero(keep) < 3:
        raise ValueError(f'nothing left after dropping settle_time = {settle_time:g} s '
                         f'of {t[-1] - t[0]:g} s of data')
    fr = sine_fit(t[keep], ref[..., keep], frequency)
    fo = sine_fit(t[keep], out[..., keep], frequency)
    with np.errstate(divide='ignore', invalid='ignore'):
        amp = 100.0 * (np.asarray(fo.amplitude) / np.asarray(fr.amplitude) - 1.0)
    phase = _wrap_deg(np.degrees(np.asarray(fo.phase_rad) - np.asarray(fr.phase_rad)))
    return SineTracking(amplitude_error_pct=_scalar(amp), phase_error_deg=_scalar(phase),
                        frequency_hz=frequency, ref_fit=fr, out_fit=fo)


def double_ten(amplitude_error_pct: Any, phase_error_deg: Any, *,
               amplitude_threshold_pct: float = 10.0, phase_threshold_deg: float = 10.0
               ) -> Any:
    """
    Return whether |amplitude error| < 10 % and |phase error| < 10 deg ("double ten").

    NaN never passes. Arrays give an array of bools.
    """
    amp = np.asarray(amplitude_error_pct, dtype=float)
    ph = np.asarray(phase_error_deg, dtype=float)
    ok = (np.abs(amp) < amplitude_threshold_pct) & (np.abs(ph) < phase_threshold_deg)
    return bool(ok) if ok.ndim == 0 else ok


@dataclass(frozen=True)
class BandwidthRow:
    """One tested frequency of a bandwidth search."""

    frequency_hz: float
    amplitude_error_pct: float
    phase_error_deg: float
    passes: bool


@dataclass(frozen=True)
class Bandwidth:
    """
    Result of :func:`double_ten_bandwidth`.

    Attributes
    ----------
    bandwidth_hz : float
        Highest tested frequency such that every tested frequency up to it passes
        (0.0 when ``f_min`` fails). The true crossing lies in
        ``[bandwidth_hz, bandwidth_hz + resolution)`` if the errors grow monotonically.
    rows : tuple of BandwidthRow
        Every tested frequency, sorted by frequency.
    first_fail_hz : float or None
        Lowest tested failing frequency (None: all passed up to ``f_max``).
    resolution : float
        Bisection resolution [Hz].
    evaluations : int
        Number of calls to ``evaluate``.

    """

    bandwidth_hz: float
    rows: tuple
    first_fail_hz: Any
    resolution: float
    evaluations: int


def double_ten_bandwidth(evaluate: Callable[[float], Any], *, f_min: float, f_max: float,
                         f_step: float = 1.0, resolution: float = 0.1,
                         amplitude_threshold_pct: float = 10.0,
                         phase_threshold_deg: float = 10.0) -> 'Bandwidth':
    """
    Search the double-ten bandwidth: a sweep, then bisection to ``resolution``.

    The sweep calls ``evaluate`` once with every frequency ``f_min, f_min + f_step, ...
    <= f_max`` (one batch); the bisection then narrows the interval between the last
    passing and the first failing sweep frequency on a grid of ``resolution``, one
    frequency per call.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(freqs) -> sequence of (amplitude_error_pct, phase_error_deg)`` (or of
        :class:`SineTracking`), one per frequency in ``freqs`` (a list of floats, Hz).
    f_min, f_max : float
        Sweep range [Hz].
    f_step : float
        Sweep step [Hz].
    resolution : float
        Bisection resolution [Hz].
    amplitude_threshold_pct, phase_threshold_deg : float
        Thresholds of :func:`double_ten`.

    """
    f_min = _check_positive(f_min, 'f_min')
    f_max = _check_positive(f_max, 'f_max')
    f_step = _check_positive(f_step, 'f_step')
    resolution = _check_positive(resolution, 'resolution')
    if f_max < f_min:
        raise ParameterError(f'parameter {"f_max"!r} = {f_max!r} is out of range: allowed '
                             f'f_max >= f_min = {f_min!r}')
    rows = {}
    calls = [0]

    def run(freqs):
        res = list(evaluate(list(freqs)))
        calls[0] += 1
        if len(res) != len(freqs):
            raise ValueError(f'evaluate returned {len(res)} results for {len(freqs)} '
                             'frequencies')
        out = []
        for f, pair in zip(freqs, res):
            if isinstance(pair, SineTracking):
                pair = (pair.amplitude_error_pct, pair.phase_error_deg)
            amp, ph = (float(pair[0]), float(pair[1]))
            ok = double_ten(amp, ph, amplitude_threshold_pct=amplitude_threshold_pct,
                            phase_threshold_deg=phase_threshold_deg)
            rows[f] = BandwidthRow(f, amp, ph, ok)
            out.append(ok)
        return out

    n = int(math.floor((f_max - f_min) / f_step + 1e-9))
    grid = [round(f_min + i * f_step, 12) for i in range(n + 1)]
    passes = run(grid)
    first_fail = next((i for i, ok in enumerate(passes) if not ok), None)
    if first_fail is None:
        bw, fail_hz = grid[-1], None
    elif first_fail == 0:
        bw, fail_hz = 0.0, grid[0]
    else:
        lo_f, hi_f = grid[first_fail - 1], grid[first_fail]
        lo, hi = 0, int(math.ceil((hi_f - lo_f) / resolution - 1e-9))
        while hi - lo > 1:
            mid = (lo + hi) // 2
            f = round(lo_f + mid * resolution, 12)
            if run([f])[0]:
                lo = mid
            else:
                hi = mid
        bw = round(lo_f + lo * resolution, 12)
        fail_hz = min(f for f, r in rows.items() if not r.passes)
    return Bandwidth(bandwidth_hz=bw, rows=tuple(rows[f] for f in sorted(rows)),
                     first_fail_hz=fail_hz, resolution=resolution, evaluations=calls[0])


@dataclass(frozen=True)
class RampMetrics:
    """
    Ramp tracking metrics on ``e = r - y`` (reference-plant.md sec. 6).

    Attributes
    ----------
    mse, mae, rmse : float or numpy.ndarray
        Mean squared error [unit^2], mean absolute error and root mean square error
        [unit]; ``mse == rmse**2`` by construction (the seed's Table 5 is not).
    mape : float or numpy.ndarray
        Mean of ``|e / r|`` over the samples with ``|r| > mape_min_ref`` (a fraction, not
        %); NaN when no sample qualifies.
    max_abs_error : float or numpy.ndarray
        Largest ``|e|`` [unit].
    unit : str
        ``'rad'`` or ``'deg'``.
    mape_min_ref : float
        Threshold on ``|r|`` [unit] used for the MAPE.
    n_samples, n_mape : int
        Samples used for the error metrics and for the MAPE.

    """

    mse: Any
    mae: Any
    rmse: Any
    mape: Any
    max_abs_error: Any
    unit: str
    mape_min_ref: float
    n_samples: int
    n_mape: int

    def to_unit(self, unit: str) -> 'RampMetrics':
        """Return the same metrics expressed in ``unit`` (``'rad'`` or ``'deg'``)."""
        if unit not in _UNITS:
            raise ParameterError(f'parameter {"unit"!r} = {unit!r} is not allowed: one of '
                                 "'rad', 'deg'")
        k = _UNITS[unit] / _UNITS[self.unit]
        return replace(self, mse=_scalar(np.asarray(self.mse) * k * k),
                       mae=_scalar(np.asarray(self.mae) * k),
                       rmse=_scalar(np.asarray(self.rmse) * k),
                       max_abs_error=_scalar(np.asarray(self.max_abs_error) * k),
                       mape_min_ref=self.mape_min_ref * k, unit=unit)


def ramp_metrics(t: np.ndarray, ref: np.ndarray, out: np.ndarray, *, unit: str = 'rad',
                 mape_min_ref: Optional[float] = None, skip_time: float = 0.0) -> 'RampMetrics':
    """
    Return MSE, MAE, RMSE and MAPE of the ramp tracking error ``e = ref - out``.

    MAPE on a ramp that starts at 0 is ill-conditioned (``|e/r|`` blows up near r = 0), so
    it is taken only where ``|r| > mape_min_ref``; by default that threshold is 10 % of the
    largest ``|r|`` (the first tenth of a ramp from 0 is left out of the MAPE only).

    Parameters
    ----------
    t : array_like, shape (T,)
        Sample times [s].
    ref : array_like, shape (T,) or (N, T)
        Reference angle [unit].
    out : array_like, shape (T,) or (N, T)
        Output angle [unit].
    unit : {'rad', 'deg'}
        Unit of ``ref`` and ``out`` (the result carries it).
    mape_min_ref : float, optional
        Threshold on ``|r|`` for the MAPE [unit].
    skip_time : float
        Samples with ``t < t[0] + skip_time`` are left out of every metric [s].

    """
    if unit not in _UNITS:
        raise ParameterError(f'parameter {"unit"!r} = {unit!r} is not allowed: one of '
                             "'rad', 'deg'")
    t = _check_time(t, min_len=1)
    ref = _check_signal(ref, t, 'ref')
    out = _check_signal(out, t, 'out')
    if not (math.isfinite(skip_time) and skip_time >= 0):
        raise ParameterError(f'parameter {"skip_time"!r} = {skip_time!r} is out of range: '
                             'allowed finite, 0 <= value')
    keep = t >= t[0] + skip_time
    if not np.any(keep):
        raise ValueError(f'skip_time = {skip_time:g} s leaves no sample')
    ref, out = np.broadcast_arrays(ref[..., keep], out[..., keep])
    err = ref - out
    if mape_min_ref is None:
        mape_min_ref = 0.1 * float(np.max(np.abs(ref)))
    elif not (math.isfinite(mape_min_ref) and mape_min_ref >= 0):
        raise ParameterError(f'parameter {"mape_min_ref"!r} = {mape_min_ref!r} is out of '
                             'range: allowed finite, 0 <= value')
    mse = np.mean(err ** 2, -1)
    mask = np.abs(ref) > mape_min_ref
    n_mape = int(np.count_nonzero(mask[(0,) * (mask.ndim - 1)]))
    with np.errstate(divide='ignore', invalid='ignore'):
        ratio = np.where(mask, np.abs(err) / np.where(mask, np.abs(ref), 1.0), 0.0)
        mape = np.where(mask.sum(-1) > 0, ratio.sum(-1) / mask.sum(-1), np.nan)
    return RampMetrics(mse=_scalar(mse), mae=_scalar(np.mean(np.abs(err), -1)),
                       rmse=_scalar(np.sqrt(mse)), mape=_scalar(mape),
                       max_abs_error=_scalar(np.max(np.abs(err), -1)), unit=unit,
                       mape_min_ref=float(mape_min_ref), n_samples=int(err.shape[-1]),
                       n_mape=n_mape)


@dataclass(frozen=True)
class StepMetrics:
    """
    Step response metrics (times from the step time, linear interpolation between samples).

    Attributes
    ----------
    rise_time : float
        Time from ``rise_low`` to ``rise_high`` of the step [s] (NaN if not reached).
    overshoot_pct : float
        ``100 max(0, peak excursion / step - 1)`` [%].
    settling_time : float
        Time after which the output stays within ``settle_band`` of the step around the
        final value [s] (NaN if it does not settle within the data).
    peak, peak_time : float
        Largest excursion in the step's direction and its time from the step [s].
    initial, final : float
        Output before the step and the target ``ref_final``.

    """

    rise_time: float
    overshoot_pct: float
    settling_time: float
    peak: float
    peak_time: float
    initial: float
    final: float


def _crossing(t, z, level):
    """Return the first time ``z`` reaches ``level`` (linear interpolation), or NaN."""
    idx = np.flatnonzero(z >= level)
    if idx.size == 0:
        return math.nan
    i = int(idx[0])
    if i == 0:
        return float(t[0])
    z0, z1 = z[i - 1], z[i]
    return float(t[i - 1] + (level - z0) / (z1 - z0) * (t[i] - t[i - 1]))


def step_metrics(t: np.ndarray, ref_final: float, out: np.ndarray, *, rise_low: float = 0.1,
                 rise_high: float = 0.9, settle_band: float = 0.02,
                 initial: Optional[float] = None, step_time: Optional[float] = None
                 ) -> 'StepMetrics':
    """
    Return rise time, overshoot and settling time of a step response.

    Parameters
    ----------
    t : array_like, shape (T,)
        Sample times [s].
    ref_final : float
        Target of the step.
    out : array_like, shape (T,)
        Output.
    rise_low, rise_high : float
        Rise-time levels as fractions of the step (0 < low < high < 1).
    settle_band : float
        Settling band as a fraction of the step.
    initial : float, optional
        Output before the step (default ``out[0]``).
    step_time : float, optional
        Time of the step (default ``t[0]``).

    """
    t = _check_time(t, min_len=2)
    out = _check_signal(out, t, 'out')
    if out.ndim != 1:
        raise ValueError('step_metrics takes one output signal of shape (T,)')
    if not (0.0 < rise_low < rise_high < 1.0):
        raise ParameterError(f'parameters rise_low/rise_high = {rise_low!r}/{rise_high!r}: '
                             'allowed 0 < rise_low < rise_high < 1')
    if not (0.0 < settle_band < 1.0):
        raise ParameterError(f'parameter {"settle_band"!r} = {settle_band!r} is out of range: '
                             'allowed 0 < value < 1')
    y0 = float(out[0]) if initial is None else float(initial)
    t0 = float(t[0]) if step_time is None else float(step_time)
    if not (math.isfinite(ref_final) and math.isfinite(y0) and math.isfinite(t0)):
        raise ValueError('ref_final, initial and step_time must be finite')
    step = float(ref_final) - y0
    if step == 0.0:
        raise ValueError('the step is zero (ref_final equals the initial output)')
    z = (out - y0) / step
    rise = _crossing(t, z, rise_high) - _crossing(t, z, rise_low)
    k = int(np.argmax(z))
    overshoot = 100.0 * max(0.0, float(z[k]) - 1.0)
    outside = np.flatnonzero(np.abs(z - 1.0) > settle_band)
    if outside.size == 0:
        settle = float(t[0]) - t0
    elif outside[-1] == t.size - 1:
        settle = math.nan
    else:
        i = int(outside[-1])
        d0, d1 = abs(z[i] - 1.0), abs(z[i + 1] - 1.0)
        settle = float(t[i] + (d0 - settle_band) / (d0 - d1) * (t[i + 1] - t[i])) - t0
    return StepMetrics(rise_time=float(rise), overshoot_pct=overshoot, settling_time=settle,
                       peak=float(out[k]), peak_time=float(t[k]) - t0, initial=y0,
                       final=float(ref_final))


@dataclass(frozen=True)
class CreepMetrics:
    """
    Stick-slip (creep) detection on a low-speed run.

    Attributes
    ----------
    reversals : int
        Episodes of the speed running against the expected direction by more than
        ``reversal_fraction`` of the expected speed, for at least ``min_duration``.
    stalls : int
        Episodes of the speed below ``stall_fraction`` of the expected speed (in the
        expected direction, reversals excluded) for at least ``min_duration``.
    creep : bool
        ``reversals > 0 or stalls > 0``.
    min_ratio, mean_ratio, max_ratio : float
        Smoothed speed over the expected speed: smallest, mean, largest.

    """

    reversals: int
    stalls: int
    creep: bool
    min_ratio: float
    mean_ratio: float
    max_ratio: float


def _episodes(mask, min_samples):
    """Count runs of True at least ``min_samples`` long."""
    if not np.any(mask):
        return 0
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return int(np.count_nonzero(ends - starts >= min_samples))


def creep_metrics(t: np.ndarray, speed: np.ndarray, *, expected_speed: float,
                  stall_fraction: float = 0.1, reversal_fraction: float = 0.1,
                  min_duration: float = 0.005, smoothing: float = 0.0,
                  skip_time: float = 0.2) -> 'CreepMetrics':
    """
    Detect stick-slip on a constant-speed run: speed reversals or stalls.

    ``speed`` is the measured speed channel of the plant (a speed sensor), not a
    difference of the quantised angle: at 2^24 counts/rev one count is 3.7e-7 rad, so a
    1 kHz angle difference moves in steps of 3.7e-4 rad/s, 21 times the seed's
    0.001 deg/s = 1.745e-5 rad/s; such a differenced speed must be smoothed (``smoothing``,
    a moving-average window in s, e.g. 0.1 s) before any threshold means something.

    Parameters
    ----------
    t : array_like, shape (T,)
        Sample times [s].
    speed : array_like, shape (T,)
        Measured shaft speed [rad/s].
    expected_speed : float
        Speed of the reference ramp [rad/s], non-zero.
    stall_fraction : float
        A stall is a speed below this fraction of the expected speed.
    reversal_fraction : float
        A reversal is a speed against the expected direction beyond this fraction.
    min_duration : float
        Shortest episode counted [s] (single noisy samples are not creep).
    smoothing : float
        Moving-average window applied to the speed first [s] (0: none).
    skip_time : float
        Start-up time excluded (the plant starts at rest) [s].

    """
    t = _check_time(t, min_len=2)
    speed = _check_signal(speed, t, 'speed')
    if speed.ndim != 1:
        raise ValueError('creep_metrics takes one speed signal of shape (T,)')
    if not (math.isfinite(expected_speed) and expected_speed != 0.0):
        raise ParameterError(f'parameter {"expected_speed"!r} = {expected_speed!r} is out of '
                             'range: allowed finite and non-zero')
    for name, value in (('stall_fraction', stall_fraction),
                        ('reversal_fraction', reversal_fraction),
                        ('min_duration', min_duration), ('smoothing', smoothing),
                        ('skip_time', skip_time)):
        if not (math.isfinite(value) and value >= 0):
            raise ParameterError(f'parameter {name!r} = {value!r} is out of range: allowed '
                                 'finite, 0 <= value')
    dt = float(np.median(np.diff(t)))
    q = speed / expected_speed
    width = int(round(smoothing / dt))
    if width > 1:
        if width > q.size:
            raise ValueError(f'smoothing window {smoothing:g} s is longer than the data')
        q = np.convolve(q, np.ones(width) / width, mode='valid')
        t = t[width - 1:]
    keep = t >= t[0] + skip_time
    q = q[keep]
    if q.size == 0:
        raise ValueError(f'skip_time = {skip_time:g} s leaves no sample')
    min_samples = max(1, int(math.ceil(min_duration / dt - 1e-9)))
    rev = _episodes(q < -reversal_fraction, min_samples)
    stalls = _episodes((q < stall_fraction) & (q >= -reversal_fraction), min_samples)
    return CreepMetrics(reversals=rev, stalls=stalls, creep=bool(rev or stalls),
                        min_ratio=float(q.min()), mean_ratio=float(q.mean()),
                        max_ratio=float(q.max()))
