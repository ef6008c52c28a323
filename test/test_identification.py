"""Friction identification core: the seed's GA (sec. 3.2), least squares, data handling."""

import dataclasses

from ehservo_ros.core.friction import friction_torque_deg, FrictionParams
from ehservo_ros.core.identification import (
    crossover_probability, evaluate, GASettings, gene_bounds, identify, load_friction_csv,
    mutation_probability, PAPER_TABLE1, prepare_points, run_ga, run_ga_loop, sse)
from ehservo_ros.core.paramspec import ParameterError, validate
import numpy as np
import pytest

TABLE2 = '/work/shared/data/friction_table2.csv'
# The seed's Table 1 model on Table 2's nine moving points (reference-plant.md sec. 5).
PAPER_RMSE = 0.033
PAPER_MAX = 0.063


def _table2():
    return load_friction_csv(TABLE2)


def test_csv_reads_table2():
    q, t = _table2()
    assert q.size == 10 and q[0] == 0.0 and t[0] == pytest.approx(24.17)
    q9, t9 = prepare_points(q, t)
    assert q9.size == 9 and np.all(q9 > 0)
    q10, _ = prepare_points(q, t, include_zero=True)
    assert q10.size == 10


def test_paper_model_figures_computed():
    q, t = prepare_points(*_table2())
    fit = evaluate(PAPER_TABLE1, q, t)
    assert fit.rmse_nm == pytest.approx(PAPER_RMSE, abs=5e-4)
    assert fit.max_abs_error_nm == pytest.approx(PAPER_MAX, abs=5e-4)
    assert fit.sse == pytest.approx(9 * fit.rmse_nm ** 2)


def test_sse_population_matches_single():
    q, t = prepare_points(*_table2())
    rng = np.random.default_rng(1)
    lo, hi = gene_bounds(q, t)
    pop = lo + (hi - lo) * rng.random((8, 6))
    many = sse(pop, q, t)
    one = [float(sse(p, q, t)) for p in pop]
    assert many.shape == (8,)
    np.testing.assert_allclose(many, one, rtol=1e-14)


def test_bounds_from_data_scale_hold_table1_signs():
    q, t = prepare_points(*_table2())
    lo, hi = gene_bounds(q, t)
    assert hi[0] == pytest.approx(2 * 24.83) and hi[3] == pytest.approx(2 * 24.83)
    assert lo[1] == pytest.approx(-20 / 0.027) and hi[4] == pytest.approx(20 / 0.027)
    assert np.all(hi[1:3] < 0) and lo[4] > 0
    k = PAPER_TABLE1.as_array()
    assert np.all(k >= lo) and np.all(k <= hi)


def test_schedules_eqs_12_13():
    s = GASettings()
    assert crossover_probability(0, s) == pytest.approx(0.9)
    assert crossover_probability(10, s) == pytest.approx(0.86)
    assert crossover_probability(99, s) == pytest.approx(s.pc_min)
    assert mutation_probability(0, s) == pytest.approx(0.1)
    assert mutation_probability(10, s) == pytest.approx(0.12)
    assert mutation_probability(99, s) == pytest.approx(s.pm_max)
    pcs = [crossover_probability(t, s) for t in range(100)]
    pms = [mutation_probability(t, s) for t in range(100)]
    assert all(a >= b for a, b in zip(pcs, pcs[1:]))
    assert all(a <= b for a, b in zip(pms, pms[1:]))


@pytest.mark.parametrize('coding, fitness', [('linear', 'inverse'), ('log', 'log'),
                                             ('linear', 'log')])
def test_ga_vectorised_equals_loop_and_is_seeded(coding, fitness):
    q, t = prepare_points(*_table2())
    s = dataclasses.replace(GASettings(), generations=25, rate_coding=coding,
                            amplitude_coding=coding, fitness=fitness)
    a = run_ga(q, t, np.random.default_rng(7), s)
    b = run_ga_loop(q, t, np.random.default_rng(7), s)
    c = run_ga(q, t, np.random.default_rng(7), s)
    d = run_ga(q, t, np.random.default_rng(8), s)
    assert a.fit.params == b.fit.params == c.fit.params
    np.testing.assert_array_equal(a.best_sse_history, b.best_sse_history)
    assert d.fit.params != a.fit.params


def test_ga_improves_and_keeps_best():
    q, t = prepare_points(*_table2())
    run = run_ga(q, t, np.random.default_rng(3))
    h = run.best_sse_history
    assert h.size == 101
    assert np.all(np.diff(h) <= 0)
    assert h[-1] < 0.5 * h[0]
    assert run.fit.sse == pytest.approx(h[-1])
    lo, hi = gene_bounds(q, t)
    k = run.fit.params.as_array()
    assert np.all(k >= lo) and np.all(k <= hi)


@pytest.mark.parametrize('seed', [0, 3])
def test_paper_settings_ga_plus_lsq_beats_table1_on_table2(seed):
    # seed settings: population 60, 100 generations, 10 runs
    r = identify(*_table2(), method='ga+lsq', runs=10, seed=seed)
    assert r.n_points == 9 and r.runs == 10 and len(r.ga_runs) == 10
    assert r.settings.population == 60 and r.settings.generations == 100
    assert r.rmse_nm <= r.paper_table1.rmse_nm
    assert r.max_abs_error_nm <= r.paper_table1.max_abs_error_nm
    assert r.ga_best.sse == min(run.fit.sse for run in r.ga_runs)
    mean = np.mean([run.fit.params.as_array() for run in r.ga_runs], axis=0)
    np.testing.assert_allclose(r.ga_mean.params.as_array(), mean)
    # the least squares can only improve on its GA starts
    assert r.lsq.sse <= r.ga_best.sse


def test_ga_alone_is_reported_not_dressed_up():
    r = identify(*_table2(), method='ga', runs=4, seed=0)
    assert r.params == r.ga_best.params and r.lsq is None and r.ga_pick == 'best'
    assert r.rmse_nm == min(run.fit.rmse_nm for run in r.ga_runs)
    mean = identify(*_table2(), method='ga', runs=4, seed=0, ga_pick='mean')
    assert mean.params == mean.ga_mean.params


def test_seed_settings_ga_alone_reaches_table1_on_table2():
    """
    Issue 16 part 6: the GA alone, the seed's settings, 10 seeds of 10 runs each.

    The median (over seeds) of what ``--method ga`` returns is at or below Table 1's RMSE
    of 0.033 N*m, and so is the median single run; the old settings (linear coding, 1/J
    fitness, one elite) stay near 0.12 N*m, the level-and-slope basin.
    """
    q, t = _table2()
    results = [identify(q, t, method='ga', runs=10, seed=s) for s in range(10)]
    for r in results:
        assert r.settings.population == 60 and r.settings.generations == 100
        assert r.runs == 10
    assert np.median([r.rmse_nm for r in results]) <= PAPER_RMSE
    single = [run.fit.rmse_nm for r in results for run in r.ga_runs]
    assert np.median(single) <= PAPER_RMSE
    old = dataclasses.replace(GASettings(), rate_coding='linear', amplitude_coding='linear',
                              fitness='inverse', elite=1, rate_floor=0.01)
    before = identify(q, t, method='ga', runs=10, seed=0, settings=old)
    assert before.rmse_nm > 0.1


def test_lsq_alone_runs_inside_bounds():
    r = identify(*_table2(), method='lsq')
    assert r.runs == 0 and r.ga_runs == () and r.lsq is not None
    lo, hi = r.bounds
    k = r.params.as_array()
    assert np.all(k >= lo - 1e-12) and np.all(k <= hi + 1e-12)
    assert np.isfinite(r.rmse_nm)


def _synthetic(q, noise=0.005, seed=0):
    k = PAPER_TABLE1.as_array()
    return k, friction_torque_deg(q, *k) + np.random.default_rng(seed).normal(0, noise, q.size)


def test_synthetic_wide_speed_range_recovers_all_six():
    # down to 0.002 deg/s, k3 * qd is O(1) at the slowest points: every parameter shows
    q = np.geomspace(0.002, 2.0, 20)
    k, t = _synthetic(q)
    r = identify(q, t, method='ga+lsq', runs=10, seed=0)
    true = evaluate(k, q, t)
    assert r.rmse_nm <= true.rmse_nm  # a least-squares optimum fits at least as well as truth
    grid = np.geomspace(0.002, 2.0, 400)
    curve = friction_torque_deg(grid, *r.params.as_array()) - friction_torque_deg(grid, *k)
    assert np.max(np.abs(curve)) < 3 * 0.005
    got = r.params.as_array()
    np.testing.assert_allclose(got[[0, 3]], k[[0, 3]], rtol=0.01)
    np.testing.assert_allclose(got[[1, 2, 4]], k[[1, 2, 4]], rtol=0.03)
    np.testing.assert_allclose(got[5], k[5], rtol=0.1)


def test_synthetic_table2_speed_range_recovers_curve_and_top_level():
    # 0.027..1 deg/s as in Table 2: tanh(k3 qd) is saturated at every point and the Stribeck
    # term trades k1 against k2 (and k3), the Coulomb rate k5 against them: only the curve over
    # the data range, k4 and k6 are identifiable (the fit lands on other k1, k2, k3, k5)
    q = np.geomspace(0.027, 1.0, 20)
    k, t = _synthetic(q)
    r = identify(q, t, method='ga+lsq', runs=10, seed=0)
    assert r.rmse_nm <= 1.5 * evaluate(k, q, t).rmse_nm
    grid = np.geomspace(0.027, 1.0, 400)
    curve = friction_torque_deg(grid, *r.params.as_array()) - friction_torque_deg(grid, *k)
    assert np.max(np.abs(curve)) < 3 * 0.005
    got = r.params.as_array()
    assert got[3] == pytest.approx(k[3], rel=0.005)
    assert got[5] == pytest.approx(k[5], rel=0.1)


def test_exact_synthetic_data_fit_is_near_exact():
    q = np.geomspace(0.002, 2.0, 20)
    k = PAPER_TABLE1.as_array()
    t = friction_torque_deg(q, *k)
    r = identify(q, t, method='ga+lsq', runs=6, seed=1)
    assert r.rmse_nm < 1e-4


@pytest.mark.parametrize('kwargs, name', [
    ({'method': 'newton'}, 'method'),
    ({'runs': 0}, 'runs'),
    ({'seed': -1}, 'seed'),
    ({'ga_pick': 'median'}, 'ga_pick'),
])
def test_bad_arguments_name_the_parameter(kwargs, name):
    with pytest.raises(ParameterError, match=name):
        identify(*_table2(), **kwargs)


@pytest.mark.parametrize('change, name', [
    ({'population': 61}, 'population'),
    ({'population': 2}, 'population'),
    ({'elite': 60}, 'elite'),
    ({'pc_min': 0.95}, 'pc_min'),
    ({'pm_max': 0.05}, 'pm_max'),
    ({'rate_coding': 'cubic'}, 'rate_coding'),
    ({'rate_floor': 30.0}, 'rate_floor'),
])
def test_bad_settings_name_the_parameter(change, name):
    with pytest.raises(ParameterError, match=name):
        validate(dataclasses.replace(GASettings(), **change))


def test_too_few_points_and_bad_arrays():
    q, t = _table2()
    with pytest.raises(ParameterError, match='points'):
        prepare_points(q[:6], t[:6])  # five moving points
    with pytest.raises(ParameterError, match='torque'):
        prepare_points(q, t[:-1])
    bad = t.copy()
    bad[3] = np.nan
    with pytest.raises(ParameterError, match='finite'):
        prepare_points(q, bad)


@pytest.mark.parametrize('text, match', [
    ('speed,torque\n1,2\n', 'header'),
    ('velocity_deg_s,torque_nm\n1,abc\n', 'line 2'),
    ('velocity_deg_s,torque_nm\n1,2,3\n', 'line 2'),
    ('velocity_deg_s,torque_nm\n1,inf\n', 'finite'),
    ('# only a comment\nvelocity_deg_s,torque_nm\n', 'no data'),
    ('', 'header'),
])
def test_bad_csv_is_refused_clearly(tmp_path, text, match):
    path = tmp_path / 'f.csv'
    path.write_text(text)
    with pytest.raises(ParameterError, match=match):
        load_friction_csv(path)


def test_missing_csv():
    with pytest.raises(ParameterError, match='cannot read'):
        load_friction_csv('/nonexistent/friction.csv')


def test_negative_speeds_use_odd_symmetry():
    q, t = prepare_points(*_table2())
    both_q = np.concatenate([q, -q])
    both_t = np.concatenate([t, -t])
    r = identify(both_q, both_t, method='ga+lsq', runs=4, seed=0)
    one = identify(q, t, method='ga+lsq', runs=4, seed=0)
    assert r.n_points == 18
    assert r.rmse_nm == pytest.approx(one.rmse_nm, rel=0.05)
    assert isinstance(r.params, FrictionParams)
