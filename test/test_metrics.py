"""Metrics on synthetic signals with known answers, and their input checks."""

import math

from ehservo_ros.core.metrics import (
    creep_metrics, double_ten, double_ten_bandwidth, ramp_metrics, sine_fit, step_metrics,
    tracking_error_at)
from ehservo_ros.core.paramspec import ParameterError
import numpy as np
import pytest

DEG = math.pi / 180.0


def test_sine_fit_known_sine():
    t = np.arange(0.0, 1.0, 1e-3)
    y = 0.3 * np.sin(2 * math.pi * 13.0 * t + 0.7) + 0.05
    fit = sine_fit(t, y, 13.0)
    assert fit.amplitude == pytest.approx(0.3, rel=1e-10)
    assert fit.phase_rad == pytest.approx(0.7, abs=1e-10)
    assert fit.offset == pytest.approx(0.05, abs=1e-10)
    assert fit.residual_rms < 1e-12
    assert fit.periods == 13


def test_delayed_scaled_sine_gives_known_errors():
    f, delay, gain = 15.0, 1.2e-3, 0.93
    t = np.arange(0.0, 2.0, 1e-3)
    ref = DEG * np.sin(2 * math.pi * f * t)
    out = gain * DEG * np.sin(2 * math.pi * f * (t - delay)) + 1e-4
    res = tracking_error_at(t, ref, out, f, settle_periods=3)
    assert res.amplitude_error_pct == pytest.approx(100 * (gain - 1), abs=1e-8)
    assert res.phase_error_deg == pytest.approx(-360.0 * f * delay, abs=1e-8)
    assert res.ref_fit.t_start >= 3 / f - 1e-12
    assert not double_ten(res.amplitude_error_pct, res.phase_error_deg,
                          phase_threshold_deg=5.0)
    assert double_ten(res.amplitude_error_pct, res.phase_error_deg)


def test_tracking_batch_signal_time_layout_and_phase_wrap():
    f = 10.0
    t = np.arange(0.0, 1.0, 1e-3)
    ref = np.sin(2 * math.pi * f * t)
    lags = np.array([0.0, 0.25, 0.6])  # fraction of a period: 0, -90, -216 -> +144 deg
    out = np.stack([np.sin(2 * math.pi * f * t - 2 * math.pi * lag) for lag in lags])
    res = tracking_error_at(t, ref, out, f, settle_time=0.2)
    np.testing.assert_allclose(res.phase_error_deg, [0.0, -90.0, 144.0], atol=1e-8)
    np.testing.assert_allclose(res.amplitude_error_pct, 0.0, atol=1e-8)


def test_double_ten_thresholds():
    assert double_ten(9.9, -9.9)
    assert not double_ten(10.0, 0.0)
    assert not double_ten(0.0, -10.5)
    assert not double_ten(float('nan'), 0.0)
    assert double_ten(14.0, 0.0, amplitude_threshold_pct=15.0)
    np.testing.assert_array_equal(double_ten([1.0, 12.0], [1.0, 1.0]), [True, False])


def _first_order(fc):
    """Errors of a first-order lag 1/(1 + s/(2 pi fc)): |G| and arg G at each f."""
    def evaluate(freqs):
        g = 1.0 / (1.0 + 1j * np.asarray(freqs) / fc)
        return [(100 * (abs(x) - 1), math.degrees(np.angle(x))) for x in g]
    return evaluate


def test_bandwidth_first_order_lag_known_crossing():
    fc = 100.0
    # phase -10 deg at f = fc tan(10 deg) = 17.633 Hz; amplitude -10 % at fc*0.4843 = 48.4
    expected = fc * math.tan(math.radians(10.0))
    calls = []
    ev = _first_order(fc)

    def counting(freqs):
        calls.append(list(freqs))
        return ev(freqs)
    bw = double_ten_bandwidth(counting, f_min=1.0, f_max=30.0, f_step=1.0, resolution=0.1)
    assert bw.bandwidth_hz <= expected < bw.bandwidth_hz + 0.1 + 1e-9
    assert bw.bandwidth_hz == pytest.approx(17.6)
    assert len(calls[0]) == 30 and all(len(c) == 1 for c in calls[1:])
    assert bw.evaluations == len(calls)
    assert bw.first_fail_hz == pytest.approx(17.7)
    passing = [r.frequency_hz for r in bw.rows if r.passes]
    assert max(passing) == bw.bandwidth_hz
    assert all(r.passes for r in bw.rows if r.frequency_hz <= bw.bandwidth_hz)


def test_bandwidth_edge_cases():
    everything = double_ten_bandwidth(lambda fs: [(0.0, 0.0)] * len(fs), f_min=1.0,
                                      f_max=5.0)
    assert everything.bandwidth_hz == 5.0 and everything.first_fail_hz is None
    nothing = double_ten_bandwidth(lambda fs: [(50.0, 0.0)] * len(fs), f_min=1.0,
                                   f_max=5.0)
    assert nothing.bandwidth_hz == 0.0 and nothing.first_fail_hz == 1.0
    with pytest.raises(ValueError, match='returned 1 results for 5'):
        double_ten_bandwidth(lambda fs: [(0.0, 0.0)], f_min=1.0, f_max=5.0)
    with pytest.raises(ParameterError, match='f_max'):
        double_ten_bandwidth(lambda fs: [], f_min=5.0, f_max=1.0)


def test_ramp_known_error():
    t = np.arange(0.0, 10.0, 1e-3)
    rate = 0.001 * DEG
    ref = rate * t
    err = 2e-6 * np.where(np.arange(t.size) % 2 == 0, 1.0, -1.0) + 1e-6  # +3e-6 / -1e-6
    m = ramp_metrics(t, ref, ref - err)
    assert m.mae == pytest.approx(2e-6, rel=1e-12)
    assert m.mse == pytest.approx(0.5 * (9e-12 + 1e-12), rel=1e-12)
    assert m.rmse ** 2 == pytest.approx(m.mse, rel=1e-12)
    assert m.max_abs_error == pytest.approx(3e-6)
    mask = ref > 0.1 * ref.max()
    assert m.n_mape == np.count_nonzero(mask)
    assert m.mape == pytest.approx(np.mean(np.abs(err[mask] / ref[mask])), rel=1e-12)
    d = m.to_unit('deg')
    assert d.unit == 'deg' and d.mae == pytest.approx(2e-6 / DEG)
    assert d.mse == pytest.approx(m.mse / DEG ** 2) and d.mape == m.mape
    assert d.to_unit('rad').rmse == pytest.approx(m.rmse)
    batch = ramp_metrics(t, ref, np.stack([ref - err, ref]))
    np.testing.assert_allclose(batch.mae, [2e-6, 0.0])


def test_second_order_step_known_overshoot():
    zeta, wn = 0.5, 20.0
    wd = wn * math.sqrt(1 - zeta ** 2)
    t = np.arange(0.0, 2.0, 1e-5)
    phi = math.acos(zeta)
    y = 1 - np.exp(-zeta * wn * t) * np.sin(wd * t + phi) / math.sqrt(1 - zeta ** 2)
    m = step_metrics(t, 1.0, y)
    assert m.overshoot_pct == pytest.approx(
        100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2)), rel=1e-6)
    assert m.peak_time == pytest.approx(math.pi / wd, abs=2e-5)
    # settling: last time the envelope-bounded response leaves the 2 % band, checked
    # against the response itself
    after = t >= m.settling_time + 1e-4
    assert np.all(np.abs(y[after] - 1) <= 0.02)
    assert np.abs(y[np.searchsorted(t, m.settling_time) - 2] - 1) > 0.02
    # 10-90 % rise time found by brute force on the fine grid
    rise = t[np.argmax(y >= 0.9)] - t[np.argmax(y >= 0.1)]
    assert m.rise_time == pytest.approx(rise, abs=2e-5)
    neg = step_metrics(t, -2.0, -2.0 * y)
    assert neg.overshoot_pct == pytest.approx(m.overshoot_pct, rel=1e-9)


def test_creep_detects_stick_slip_and_passes_clean_ramp():
    dt = 1e-3
    t = np.arange(0.0, 20.0, dt)
    v = 0.001 * DEG
    rng = np.random.default_rng(1)
    clean = v * (1 + 0.02 * rng.standard_normal(t.size))
    res = creep_metrics(t, clean, expected_speed=v)
    assert not res.creep and res.reversals == 0 and res.stalls == 0
    assert res.mean_ratio == pytest.approx(1.0, abs=0.01)
    # stick-slip: stuck for 0.4 s, then a slip at 5x speed with a small rebound
    phase = np.mod(t, 0.5)
    stick = np.where(phase < 0.4, 0.0, 5 * v)
    stick[(phase >= 0.48) & (phase < 0.49)] = -0.5 * v
    res = creep_metrics(t, stick, expected_speed=v)
    assert res.creep and res.stalls >= 39 and res.reversals >= 39
    # a differenced quantised angle is noise at this speed unless smoothed
    counts = 2 ** 24 / (2 * math.pi)
    angle = np.round(v * t * counts) / counts
    diffed = np.concatenate([[0.0], np.diff(angle) / dt])
    assert creep_metrics(t, diffed, expected_speed=v).creep
    assert not creep_metrics(t, diffed, expected_speed=v, smoothing=0.5,
                             min_duration=0.05, skip_time=1.0).creep


@pytest.mark.parametrize('call, match', [
    (lambda: sine_fit(np.arange(0, 0.05, 1e-3), np.zeros(50), 13.0), 'too short'),
    (lambda: sine_fit(np.arange(0, 1, 1e-3), np.full(1000, np.nan), 13.0), 'NaN'),
    (lambda: sine_fit(np.arange(0, 1, 1e-3), np.zeros(999), 13.0), 'shape'),
    (lambda: sine_fit(np.arange(0, 1, 0.1), np.zeros(10), 13.0), 'too coarse'),
    (lambda: sine_fit(np.arange(0, 1, 1e-3), np.zeros(1000), float('nan')), 'frequency'),
    (lambda: tracking_error_at(np.arange(0, 1, 1e-3), np.zeros(1000), np.zeros(1000), 13.0,
                               settle_time=0.95), 'too short'),
    (lambda: ramp_metrics([0.0, 1.0], [0.0, 1.0], [0.0, 1.0], unit='grad'), 'unit'),
    (lambda: ramp_metrics([0.0, 1.0], [0.0, np.inf], [0.0, 1.0]), 'NaN or inf'),
    (lambda: step_metrics([0.0, 1.0], 0.0, [0.0, 0.0]), 'zero'),
    (lambda: step_metrics([0.0, 1.0], 1.0, [0.0, 1.0], rise_low=0.9, rise_high=0.1),
     'rise_low'),
    (lambda: creep_metrics([0.0, 1.0], [1.0, 1.0], expected_speed=0.0), 'expected_speed'),
    (lambda: creep_metrics([1.0, 0.0], [1.0, 1.0], expected_speed=1.0), 'increasing'),
])
def test_invalid_inputs_raise_clearly(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_bandwidth_accepts_sine_tracking_from_a_batch_of_signals():
    # a pure delay of 1.5 ms: phase -10 deg at 10/(360*0.0015) = 18.52 Hz
    delay = 1.5e-3
    t = np.arange(0.0, 2.0, 1e-4)

    def evaluate(freqs):
        out = []
        for f in freqs:
            ref = np.stack([np.sin(2 * math.pi * f * t)] * 2)
            y = np.stack([np.sin(2 * math.pi * f * (t - delay)),
                          0.5 * np.sin(2 * math.pi * f * t)])
            res = tracking_error_at(t, ref, y, f, settle_periods=2)
            np.testing.assert_allclose(res.amplitude_error_pct, [0.0, -50.0], atol=1e-6)
            out.append(tracking_error_at(t, ref[0], y[0], f, settle_periods=2))
        return out
    bw = double_ten_bandwidth(evaluate, f_min=10.0, f_max=25.0, f_step=2.0)
    assert bw.bandwidth_hz == pytest.approx(18.5)
