"""The late-command rule in the plant station and the controller's side, without ROS (issue 14)."""

from pathlib import Path

from ehservo_ros.core.controllers import make_controller
from ehservo_ros.core.plant_params import load_plant_params
from ehservo_ros.core.reference import Reference
from ehservo_ros.core.safety import SafetyParams
from ehservo_ros.core.station import PlantStation
from ehservo_ros.core.timing import (CommandHorizon, HorizonParams, HorizonSender,
                                     MissingCommandRule, state_answer)
import numpy as np
import pytest

PLANT = load_plant_params(Path(__file__).resolve().parents[1] / 'config' / 'plant.yaml')
TIMEOUT = SafetyParams().cmd_timeout_steps


def _tick(station, stamp, answer=None):
    """One real-time period as plant_node runs it: publish the state, answer or miss, step."""
    station.published(stamp)
    if answer is None:
        station.late()
    else:
        verdict = station.take(answer)
        assert verdict.accepted
        station.hold(verdict.value)
        station.answered(0, verdict.value)
    station.advance()


def test_rule_last_is_the_old_behaviour_bit_for_bit():
    old, new = PlantStation(PLANT, SafetyParams()), PlantStation(PLANT, SafetyParams())
    # the old real-time step: a late period steps with the held command
    for k in range(60):
        u = 0.3 if k % 3 else None
        if u is not None:
            old.take(u)
            old.hold(u)
        old.advance()
        _tick(new, k, u)
    assert np.array_equal(old.sim.x, new.sim.x)
    assert new.late_periods == 0 and new.u == old.u


def test_horizon_rule_applies_the_prediction_and_the_watchdog_counts_from_its_end():
    st = PlantStation(PLANT, SafetyParams(), missing_command='horizon', feedback=0.5)
    _tick(st, 1000, 0.4)            # state 0 answered with 0.4
    ff = np.linspace(0.1, 0.2, TIMEOUT + 11)
    assert st.set_horizon(1000, ff)  # predicted after state 0
    rule = MissingCommandRule('horizon', 0.5)
    rule.command(0, 0.4)
    rule.set_horizon(0, ff)
    for k in range(1, TIMEOUT + 11):
        _tick(st, 1000 + k)
        assert st.u == pytest.approx(rule.missing(k))
        # a prediction counts as a command: never expired inside the horizon
        assert not st.watchdog.expired and st.applied() == st.u
    assert st.late_periods == TIMEOUT + 10
    # beyond the horizon: the last command held, and the watchdog counts from there
    for _ in range(TIMEOUT):
        _tick(st, 0)
    assert st.watchdog.expired and st.applied() == 0.0
    assert st.status()['horizons_received'] == 1


def test_horizon_of_an_unknown_state_or_invalid_is_refused_and_counted():
    st = PlantStation(PLANT, SafetyParams(), missing_command='horizon')
    st.published(5)
    assert not st.set_horizon(6, [0.1, 0.2])
    assert not st.set_horizon(5, None)
    assert st.horizons_rejected == 2 and st.horizons_received == 0
    _tick(st, 5)
    assert st.u == 0.0   # no command ever: null


def test_horizon_values_are_judged_as_commands_are():
    """A NaN or absurd value refuses the whole horizon; beyond the limit, values are clamped."""
    limit = PLANT.hydraulics.command_limit
    st = PlantStation(PLANT, SafetyParams(), missing_command='horizon')
    st.published(5)
    for bad in ([0.1, float('nan')], [0.1, float('inf')], [0.1, 1000.0 * limit], []):
        assert not st.set_horizon(5, bad), bad
    assert st.horizons_rejected == 4 and st.horizons_received == 0
    # the command answering state 5 and the horizon after it, then two late periods
    verdict = st.take(0.0)
    st.hold(verdict.value)
    st.answered(0, verdict.value)
    assert st.set_horizon(5, [0.0, 3.0 * limit, -3.0 * limit])
    st.advance()
    _tick(st, 6)
    assert st.u == limit and np.isfinite(st.sim.x).all()
    _tick(st, 7)
    assert st.u == -limit and np.isfinite(st.sim.x).all()


def test_null_rule_and_the_late_answer_of_an_older_state():
    st = PlantStation(PLANT, SafetyParams(), missing_command='null')
    _tick(st, 0, 0.5)
    _tick(st, 1)
    assert st.u == 0.0 and st.late_periods == 1
    # a late answer to state 1 arrives while state 2 waits: it answers k - 1
    st.published(2)
    st.take(0.25)
    st.hold(0.25)
    st.answered(1, 0.25)
    assert st.rule.k == 1 and st.rule.u == 0.25


def test_reset_fault_forgets_the_horizon():
    st = PlantStation(PLANT, SafetyParams(), missing_command='horizon')
    _tick(st, 0, 0.4)
    st.set_horizon(0, [0.3] * 30)
    st.reset_fault()
    _tick(st, 1)
    assert st.u == 0.0


def test_state_answer_thresholds():
    kw = {'stale_timeout': 0.02, 'cmd_timeout_steps': 20}
    assert state_answer(0.0005, 1e-3, **kw) == 'fresh'
    assert state_answer(0.002, 1e-3, **kw) == 'late'
    # issue 15: the controller commands null on stale states, those the plant gave up on
    assert state_answer(0.021, 1e-3, **kw) == 'stale'
    # with horizons the plant holds on until the horizon's end plus the watchdog
    assert state_answer(0.021, 1e-3, horizon_steps=50, **kw) == 'late'
    assert state_answer(0.071, 1e-3, horizon_steps=50, **kw) == 'stale'
    assert state_answer(0.015, 1e-3, stale_timeout=0.01, cmd_timeout_steps=5) == 'stale'


def test_sender_answers_a_backlog_as_the_plant_applies_it():
    dt = PLANT.integrator.step
    hz = HorizonParams()
    pred = CommandHorizon('smc_plus', PLANT, dt=dt, steps=hz.steps, every=hz.every)
    sender = HorizonSender(pred, hz.feedback)
    ref = Reference(r=0.1, rd=0.5, rdd=2.0, rddd=0.0)
    sender.command(0.3)
    ff = sender.predict(0.0, ref)
    assert ff is not None and ff.shape == (hz.steps + 1,)
    assert sender.predict(0.0, ref) is None      # not due again at the same state
    plant = MissingCommandRule('horizon', hz.feedback)
    plant.command(0, 0.3)
    plant.set_horizon(0, ff)
    assert [sender.late() for _ in range(3)] == [plant.missing(k) for k in (1, 2, 3)]
    sender.reset()
    assert sender.late() == 0.0
    # without horizons: the last command
    last = HorizonSender(None)
    last.command(0.7)
    assert last.late() == 0.7 and last.predict(0.0, ref) is None
    make_controller('smc_plus', PLANT, dt=dt)   # the predictor's law builds alone too


def test_catch_up_steps_the_periods_a_late_tick_left_out_with_the_rule():
    # a tick 3.4 periods late: the plant steps 3 periods before it publishes again, each
    # with the rule's command, as the offline loop (which never waits) does
    live = PlantStation(PLANT, SafetyParams(), missing_command='horizon', feedback=0.5)
    offline = PlantStation(PLANT, SafetyParams(), missing_command='horizon', feedback=0.5)
    for st in (live, offline):
        _tick(st, 0, 0.4)
        assert st.set_horizon(0, np.full(10, 0.25))
    assert live.catch_up(1) == 0                 # on time: nothing to catch up
    # the tick of step 1 comes at 4.4 periods: steps 1, 2, 3 caught up, state 4 published
    assert live.catch_up(4) == 3 and live.k == 4 and live.caught_up == 3
    for k in (1, 2, 3):
        offline.late()
        offline.advance()
    assert np.array_equal(live.sim.x, offline.sim.x) and live.u == offline.u
    assert live.status()['caught_up_steps'] == 3
    # a command answers the state it answers, counted over the gaps: state 4 published,
    # the next tick late again (steps 4-6 caught up), state 7 published, then the answer
    # to state 4 arrives with one state still waiting (k - waiting would say step 6)
    live.published(4000)
    assert live.catch_up(7) == 3
    live.published(7000)
    verdict = live.take(0.3)
    live.hold(verdict.value)
    live.answered(1, verdict.value)
    assert live.rule.k == 4
    # with no gap the old arithmetic holds: k - waiting
    st = PlantStation(PLANT, SafetyParams(), missing_command='horizon')
    for k in range(3):
        _tick(st, k, 0.1)
    st.published(10)
    st.advance()
    st.published(11)
    st.answered(1, 0.2)
    assert st.rule.k == 3


def test_catch_up_is_bounded_per_tick():
    # a plant process stopped for 5 s must not step 5000 periods in one callback
    st = PlantStation(PLANT, SafetyParams(), missing_command='horizon')
    _tick(st, 0, 0.1)
    assert st.catch_up(5000) == PlantStation.CATCH_UP_MAX
    assert st.k == 1 + PlantStation.CATCH_UP_MAX and st.finite()
