"""Timing faults offline: the timing model, its fit, the missing-command rule (issue 14)."""

import math

from ehservo_ros.core.closed_loop import simulate
from ehservo_ros.core.paramspec import ParameterError
from ehservo_ros.core.plant_params import PlantParams
from ehservo_ros.core.reference import Reference, stack_references
from ehservo_ros.core.signals import ShapedSetpoints, Sine
from ehservo_ros.core.timing import (CommandHorizon, extrapolate, first_trip, fit_latencies,
                                     MissingCommandRule, TimingEvents, TimingModel,
                                     TimingParams)
import numpy as np
import pytest

DT = 1e-3


def test_events_are_seeded_and_deterministic():
    tp = TimingParams(latency=4e-4, jitter=0.5, stall_rate=30.0, stall_mean=5e-3, loss=0.01,
                      seed=7)
    a, b = TimingModel(tp, DT).events(5000), TimingModel(tp, DT).events(5000)
    assert np.array_equal(a.arrival, b.arrival) and np.array_equal(a.repeat, b.repeat)
    c = TimingModel(TimingParams(**{**tp.__dict__, 'seed': 8}), DT).events(5000)
    assert not np.array_equal(a.arrival, c.arrival)


def test_delivery_is_in_order_and_stalls_make_late_runs():
    tp = TimingParams(latency=3e-4, jitter=0.2, stall_rate=20.0, stall_mean=8e-3, seed=3)
    ev = TimingModel(tp, DT).events(20000)
    absolute = np.arange(20000) * DT + ev.arrival
    assert np.all(np.diff(absolute) >= 0.0)
    # about 20 stalls/s of ~8 ms: ~16 % of the steps late, in runs, not scattered
    assert 5.0 < ev.miss_pct < 30.0
    late = ev.late.astype(int)
    runs = np.count_nonzero(np.diff(late) == 1)
    assert runs < 0.5 * np.count_nonzero(late)
    # the backlog rule fires inside stalls only
    assert ev.repeat.any() and not ev.repeat[~ev.late].any()


def test_no_faults_without_stalls_and_losses_lost():
    ev = TimingModel(TimingParams(latency=2e-4, jitter=0.1), DT).events(3000)
    assert ev.miss_pct == 0.0 and not ev.repeat.any()
    ev = TimingModel(TimingParams(loss=0.1, seed=1), DT).events(10000)
    assert 0.07 < np.mean(np.isinf(ev.arrival)) < 0.13


def test_bad_parameters_are_refused_with_the_name():
    with pytest.raises(ParameterError, match='jitter'):
        TimingModel(TimingParams(jitter=-1.0), DT)
    with pytest.raises(ParameterError, match='hold'):
        MissingCommandRule('sometimes')
    with pytest.raises(ParameterError, match='latency'):
        fit_latencies([1e-4] * 5, DT)


def test_fit_recovers_the_model_it_was_drawn_from():
    tp = TimingParams(latency=4e-4, jitter=0.3, stall_rate=15.0, stall_mean=6e-3, seed=2)
    ev = TimingModel(tp, DT).events(60000)
    fit = fit_latencies(ev.arrival, DT)
    assert fit.latency == pytest.approx(tp.latency, rel=0.05)
    assert fit.jitter == pytest.approx(tp.jitter, rel=0.15)
    # stalls that merge or fall short of a deadline are seen as fewer, longer ones
    assert fit.stall_rate == pytest.approx(tp.stall_rate, rel=0.35)
    refit = TimingModel(fit, DT).events(60000)
    assert refit.miss_pct == pytest.approx(ev.miss_pct, rel=0.25)


def test_rule_last_null_and_horizon():
    last, null = MissingCommandRule('last'), MissingCommandRule('null')
    for rule in (last, null):
        assert rule.fresh(0, 2.0) == 2.0
    assert last.missing(1) == 2.0 and null.missing(1) == 0.0
    rule = MissingCommandRule('horizon', feedback=0.5)
    assert rule.missing(0) == 0.0                    # nothing yet: null
    assert rule.fresh(10, 3.0) == 3.0
    assert rule.missing(11) == 3.0                   # no horizon: holds the last
    rule.set_horizon(10, [1.0, 1.5, 2.0, 2.5])       # ff for periods 10..13
    # ff of the period plus the last command's feedback (3 - 1), halved per period
    assert rule.missing(11) == pytest.approx(1.5 + 0.5 * 2.0)
    assert rule.missing(12) == pytest.approx(2.0 + 0.25 * 2.0)
    assert rule.covers(13) and not rule.covers(14)
    assert rule.missing(20) == 3.0                   # beyond the horizon: the last command
    rule.command(12, 2.2)                            # a late answer to state 12 arrives
    assert rule.missing(13) == pytest.approx(2.5 + 0.5 * (2.2 - 2.0))
    rule.set_horizon(5, [9.0])                       # an older horizon never replaces
    assert rule.horizon_k == 10


def test_extrapolate_is_the_constant_jerk_motion():
    ref = Reference(0.1, 0.2, 3.0, 40.0)
    fut = extrapolate(ref, np.array([0.0, 0.01]))
    assert fut.r[0] == 0.1 and fut.rdd[1] == pytest.approx(3.4)
    assert fut.r[1] == pytest.approx(0.1 + 0.002 + 1.5e-4 + 40.0e-6 / 6.0)


def test_horizon_predicts_the_lockstep_commands_on_the_reference():
    pp = PlantParams()
    sig = Sine(amplitude=math.radians(1.0), frequency=5.0)
    res = simulate(pp, 'smc_plus', sig, 1.0)
    hz = CommandHorizon('smc_plus', pp, dt=DT, steps=10, every=5)
    k = 600
    ff = hz.predict(k, res.t[k], sig.evaluate(res.t[k]))
    assert ff.shape == (11,) and hz.predict(k + 1, 0.0, sig.evaluate(0.0)) is None
    # tracking well, the commands are the feed-forward: within 2 % of the command swing
    swing = np.ptp(res.u[0, 500:])
    assert np.max(np.abs(ff - res.u[0, k:k + 11])) < 0.02 * swing


def test_zero_latency_is_bit_identical_to_lockstep():
    pp = PlantParams()
    sig = Sine(amplitude=math.radians(1.0), frequency=13.0)
    lock = simulate(pp, 'smc_plus', sig, 0.3)
    rt = simulate(pp, 'smc_plus', sig, 0.3, timing=TimingModel(TimingParams(jitter=0.2), DT),
                  hold='horizon', horizon=CommandHorizon('smc_plus', pp, dt=DT))
    assert rt.events.miss_pct == 0.0
    assert np.array_equal(lock.x, rt.x) and np.array_equal(lock.u, rt.u)
    assert lock.events is None and lock.u_sent is None


def test_events_beyond_their_length_are_an_error():
    ev = TimingEvents(arrival=np.zeros(10), repeat=np.zeros(10, dtype=bool), dt=DT)
    with pytest.raises(ParameterError, match='timing events cover 10 steps'):
        simulate(PlantParams(), 'pid', Sine(amplitude=0.01, frequency=1.0), 0.02, timing=ev)


def _setpoints(hold, horizon, tp):
    pp = PlantParams()
    sig = ShapedSetpoints([0.5, -0.3], [0.2, 2.2], 4.0)
    kw = {} if horizon is None else {'horizon': CommandHorizon('smc_plus', pp, dt=DT)}
    res = simulate(pp, 'smc_plus', sig, 4.0, timing=TimingModel(tp, DT), hold=hold, **kw)
    return res, first_trip(res)


def test_late_commands_trip_with_the_old_rule_and_not_with_the_horizon():
    """Issue 14's observation, offline: stalls on a setpoint move; the chosen rule holds."""
    tp = TimingParams(latency=4e-4, jitter=0.5, stall_rate=50.0, stall_mean=10e-3, seed=1)
    old, fault = _setpoints('last', None, tp)
    # the old rule runs away: it trips, or (with the cross-port relief valves, whose setting
    # the over-pressure trip follows) the load pressure goes beyond the supply pressure, which
    # the valve alone cannot do: the shaft pumps against a closing spool (22.5 MPa here)
    supply = PlantParams().hydraulics.supply_pressure
    assert (fault is not None and fault.kind in ('overpressure', 'following_error')) or \
        np.max(np.abs(old.x[0, 2])) > supply
    res, fault = _setpoints('horizon', True, tp)
    assert fault is None
    assert abs(res.theta[0, 2199] - 0.5) < 1e-3 and abs(res.theta[0, -1] + 0.3) < 1e-3
    assert np.max(np.abs(res.x[0, 2])) < 0.8 * 21e6


def test_shaped_setpoints_follow_the_shaper():
    sig = ShapedSetpoints([0.5], [0.1], 2.0)
    assert sig.evaluate(0.0).r == 0.0 and sig.evaluate(0.05).rd == 0.0
    assert sig.evaluate(2.0).r == 0.5 and sig.evaluate(0.4).rd > 0.5
    with pytest.raises(ParameterError, match='times'):
        ShapedSetpoints([0.5, 0.1], [1.0, 0.5], 2.0)


def test_horizon_knots_and_their_linear_expansion():
    from ehservo_ros.core.timing import expand_horizon, horizon_knots
    assert horizon_knots(50, 5).tolist() == list(range(0, 51, 5))
    assert horizon_knots(12, 5).tolist() == [0, 5, 10, 12]
    assert horizon_knots(3, 1).tolist() == [0, 1, 2, 3]
    assert horizon_knots(20, 5, breaks=[13]).tolist() == [0, 5, 10, 12, 13, 15, 20]
    with pytest.raises(ParameterError, match='knot'):
        horizon_knots(10, 0)
    ff = expand_horizon([0, 5, 10, 12], [1.0, 2.0, 0.0, 1.0])
    assert ff.tolist() == pytest.approx([1.0, 1.2, 1.4, 1.6, 1.8, 2.0, 1.6, 1.2, 0.8, 0.4,
                                         0.0, 0.5, 1.0])
    two = expand_horizon([0, 2], np.array([[0.0, 1.0], [2.0, 3.0]]))
    assert two.tolist() == [[0.0, 1.0], [1.0, 2.0], [2.0, 3.0]]


def test_sparse_horizon_is_within_its_tolerance_and_exact_at_its_knots():
    """Knots every 5 periods, more where the line misses (the reversal's spike) by 1 mV."""
    from ehservo_ros.core.timing import refine_knots
    pp = PlantParams()
    sig = Sine(amplitude=math.radians(1.0), frequency=5.0)
    full = CommandHorizon('smc_plus', pp, dt=DT, steps=50, every=5)
    sparse = CommandHorizon('smc_plus', pp, dt=DT, steps=50, every=5, knot=5)
    # the jerk of the extrapolated reference ends after 10 ms: both sides are knots
    assert sparse.base_knots.tolist() == [0, 5, 10, 11] + list(range(15, 51, 5))
    points = []
    for t in np.arange(0.6, 0.8, 0.005):  # a speed reversal at 0.748 s
        ref = sig.evaluate(t)
        a, b = full.feedforward(t, ref), sparse.feedforward(t, ref)
        assert a.shape == b.shape == (51,)
        assert np.array_equal(a[sparse.knots], b[sparse.knots])
        assert np.max(np.abs(a - b)) <= 0.001, t
        points.append(len(sparse.knots))
    assert min(points) == 12 and max(points) > 12 and np.median(points) < 20, points
    # a batch gives each column its own knots, the same as one by one
    ref = sig.evaluate(0.73)
    col = sparse.feedforward(0.73, ref)
    batch = CommandHorizon('smc_plus', pp, dt=DT, steps=50, every=5, knot=5, batch=2)
    two = batch.feedforward(0.73, Reference(*(np.array([v, v]) for v in
                                              (ref.r, ref.rd, ref.rdd, ref.rddd))))
    assert np.array_equal(two[:, 0], col) and np.array_equal(two[:, 1], col)
    assert refine_knots(np.zeros(11), [0, 10], 0.0).tolist() == [0, 10]


def test_batch_horizon_equals_the_scalar_one_per_column():
    pp = PlantParams()
    batch = CommandHorizon('smc_plus', pp, dt=DT, steps=8, every=1, batch=3)
    one = CommandHorizon('smc_plus', pp, dt=DT, steps=8, every=1)
    ref = Reference(np.array([0.1, 0.2, 0.3]), np.array([0.5, 0.1, -0.2]),
                    np.array([3.0, 1.0, 0.0]), np.array([10.0, 0.0, -5.0]))
    ff = batch.feedforward(0.1, ref)
    assert ff.shape == (9, 3)
    for i in range(3):
        col = Reference(*(float(v[i]) for v in (ref.r, ref.rd, ref.rdd, ref.rddd)))
        assert np.array_equal(one.feedforward(0.1, col), ff[:, i])


def test_sweep_accepts_timing_faults_and_the_rule_matters():
    from ehservo_ros.core.sweep import sine_sweep
    tp = TimingParams(latency=4e-4, jitter=0.5, stall_rate=50.0, stall_mean=10e-3, seed=1)
    kw = {'settle_time': 0.5, 'periods': 6}
    lock = sine_sweep('smc_plus', [5.0], **kw)['smc_plus'][0]
    last = sine_sweep('smc_plus', [5.0], timing=tp, hold='last', **kw)['smc_plus'][0]
    horizon = sine_sweep('smc_plus', [5.0], timing=tp, hold='horizon', **kw)['smc_plus'][0]
    assert lock.passes and not last.passes
    assert abs(horizon.amplitude_error_pct - lock.amplitude_error_pct) < \
        abs(last.amplitude_error_pct - lock.amplitude_error_pct)


def test_state_share_sets_the_backlog_and_is_fitted():
    tp = TimingParams(latency=2e-3, jitter=0.2, state_share=0.9, seed=4)
    ev = TimingModel(tp, DT).events(5000)
    # the state is 1.8 ms old at the controller: most are answered by the backlog rule
    assert ev.repeat.mean() > 0.5
    half = TimingModel(TimingParams(latency=2e-3, jitter=0.2), DT).events(5000)
    assert half.repeat.mean() < 0.05
    fit = fit_latencies(TimingModel(TimingParams(latency=4e-4, jitter=0.2), DT).events(
        5000).arrival, DT, state_age=3e-4)
    assert fit.state_share == pytest.approx(0.75, rel=0.05)


def test_sweep_cli_takes_timing_and_refuses_a_bad_value():
    import contextlib
    import io
    import json
    from ehservo_ros.cli import main
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(['sweep', '--controller', 'smc_plus', '--f-min', '5', '--f-max', '5',
                     '--timing', 'stall_rate=50', '--timing', 'stall_mean=0.01',
                     '--hold', 'last', '--json'])
    assert code == 0
    assert json.loads(buf.getvalue())['bandwidth_hz'] == 0.0   # the old rule fails at 5 Hz
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(['sweep', '--f-min', '5', '--f-max', '5', '--timing', 'jitter=-1'])
    assert code == 2 and 'jitter' in buf.getvalue()


def test_horizon_uses_the_future_it_is_given_and_extrapolates_beyond():
    sig = Sine(amplitude=math.radians(1.0), frequency=5.0)
    hz = CommandHorizon('smc_plus', PlantParams(), dt=DT, steps=50, every=5)
    t = 0.0123
    ref = sig.evaluate(t)
    m = 20
    fut = [sig.evaluate(t + i * DT) for i in range(m)]
    future = stack_references(fut)
    got = hz.future_reference(ref, future)
    # the given samples as they are, then the last carried ahead with its jerk held
    np.testing.assert_array_equal(got.r[:m - 1], future.r[:m - 1])
    tail = extrapolate(fut[-1], hz.lead[m - 1:] - hz.lead[m - 1], jerk_time=hz.jerk_time)
    np.testing.assert_allclose(got.r[m - 1:], tail.r, rtol=0, atol=1e-15)
    # far closer to the sine than one sample extrapolated (its error grows with the lead)
    exact = np.array([sig.evaluate(t + i * DT).r for i in range(51)])
    plain = hz.future_reference(ref)
    assert np.abs(got.r[:m] - exact[:m]).max() < 1e-15
    assert np.abs(got.r - exact).max() < 0.2 * np.abs(plain.r - exact).max()
    # none or one sample: the extrapolation of the current one, unchanged
    one = Reference(*(np.array([v]) for v in (ref.r, ref.rd, ref.rdd, ref.rddd)))
    for f in (None, one):
        np.testing.assert_array_equal(hz.future_reference(ref, f).r, plain.r)


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_horizon_on_the_future_cuts_the_sine_amplitude_error_under_stalls(seed):
    # the model fitted to a live run at normal priority (7 ms stalls 108 times a second):
    # extrapolated from one sample the horizon overshot the 5 Hz sine by 2.3-5.5 points
    # over these seeds, 0.4-1.1 on 20 periods of its future (2.5 s runs)
    from ehservo_ros.core.controllers import limit_bandwidth
    from ehservo_ros.core.metrics import tracking_error_at
    from ehservo_ros.core.sweep import config_for
    plant = PlantParams()
    cfg = limit_bandwidth(config_for('smc_plus'), 100.0)
    live = TimingParams(latency=6.1e-4, jitter=0.21, stall_rate=107.6, stall_mean=6.9e-3,
                        stall_max=0.31, seed=seed)
    sig = Sine(amplitude=math.radians(1.0), frequency=5.0)
    errors = []
    for preview in (0, 20):
        res = simulate(plant, cfg, sig, 2.5, timing=TimingModel(live, DT), hold='horizon',
                       horizon=CommandHorizon(cfg, plant, dt=DT, steps=50, every=5, knot=5,
                                              preview=preview))
        fit = tracking_error_at(res.t, res.r[0], res.theta[0], 5.0, settle_time=0.5)
        errors.append(abs(float(fit.amplitude_error_pct)))
    assert errors[1] < 0.5 * errors[0], errors


def test_batch_preview_is_what_the_last_period_before_the_next_batch_holds():
    from ehservo_ros.core.reference import batch_preview, ReferenceBatch
    assert batch_preview(10, 30) == 21 and batch_preview(1, 30) == 30
    # the controller's view in the last period before the next batch: tau = (batch - 1) h
    refs = [Reference(0.001 * i, 0.0) for i in range(30)]
    batch = ReferenceBatch(tuple(refs), DT)
    assert len(batch.ahead(9 * DT, 100).r) == batch_preview(10, 30)
    for bad in ((0, 30), (31, 30)):
        with pytest.raises(ValueError, match='batch_span'):
            batch_preview(*bad)
