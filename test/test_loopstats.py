"""The loop statistics' sample windows: the same numbers as numpy, at any fill (issue 14)."""

import math

from ehservo_ros.nodes.loopstats import LoopStats, SampleWindow, WINDOW
import numpy as np
import pytest


@pytest.mark.parametrize('count', [1, 2, 7, 100, 101, 250])
def test_a_sample_window_gives_numpy_s_statistics_before_and_after_it_wraps(count):
    rng = np.random.default_rng(count)
    samples = rng.lognormal(-7.0, 1.0, size=count)
    window = SampleWindow(100)
    for value in samples:
        window.add(value)
    kept = samples[-100:]
    assert len(window) == kept.size
    np.testing.assert_array_equal(window.values(), kept)
    assert window.mean() == pytest.approx(np.mean(kept), rel=1e-12)
    assert window.std() == pytest.approx(np.std(kept), rel=1e-12, abs=1e-18)
    assert window.largest() == np.max(kept)
    qs = (0, 1, 50, 90, 99, 99.9, 100)
    np.testing.assert_allclose(window.percentiles(*qs), np.percentile(kept, qs), rtol=1e-12)


def test_an_empty_sample_window_gives_nan():
    window = SampleWindow(10)
    assert len(window) == 0 and window.values().size == 0
    assert all(math.isnan(v) for v in (window.mean(), window.std(), window.largest()))
    assert all(math.isnan(v) for v in window.percentiles(50, 99))


def test_loop_stats_summarise_the_last_window_of_samples():
    stats = LoopStats('ehservo/test', period=1e-3)
    n = WINDOW + 1234
    latencies = np.linspace(1e-4, 2e-3, n) ** 2
    for value in latencies:
        stats.latency(value)
        stats.computed(0.0)  # a compute time since perf_counter 0: large, finite
    kept = latencies[-WINDOW:]
    s = stats.summary()
    assert s['latency_p50_us'] == pytest.approx(np.percentile(kept, 50) * 1e6, rel=1e-12)
    assert s['latency_p99_us'] == pytest.approx(np.percentile(kept, 99) * 1e6, rel=1e-12)
    assert stats.latency_samples() == kept.tolist()
    assert s['compute_max_us'] > 0.0 and math.isnan(s['period_mean_us'])


def test_the_diagnostics_benchmark_finds_the_same_numbers_as_the_list_based_summary():
    import json
    import subprocess
    import sys
    from pathlib import Path
    script = Path(__file__).resolve().parents[1] / 'benchmarks' / 'diagnostics_cost.py'
    proc = subprocess.run([sys.executable, str(script), '--json', '--repeat', '3'],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout)
    assert out['same_numbers'] is True
    assert out['frozen_objects'] > 0
