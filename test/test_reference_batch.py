"""Reference batches: the core batch, its message, the command node's limits, the bag's view."""

import math

from ehservo_ros.analysis.bagdata import _unbatch
from ehservo_ros.core.paramspec import from_mapping, ParameterError
from ehservo_ros.core.reference import (CLOCK_TOLERANCE, Reference, reference_time,
                                        ReferenceBatch)
from ehservo_ros.core.signals import make_signal, SetpointShaper
from ehservo_ros.nodes.command_node import CommandNodeParams
from ehservo_ros.nodes.common import ns_from_stamp
from ehservo_ros.nodes.refmsg import decode_batch, decode_reference, encode_batch
import numpy as np
import pytest

H = 1e-3


def _shaped(n, target=0.5):
    shaper = SetpointShaper(1.0, 20.0, 1000.0, H)
    shaper.reset(0.0)
    shaper.set_target(target)
    return [shaper.step() for _ in range(n)]


def test_batch_samples_by_period_and_holds_at_both_ends():
    refs = _shaped(31)
    batch = ReferenceBatch.from_points([x.r for x in refs], [x.rd for x in refs],
                                       [x.rdd for x in refs], H)
    assert len(batch.refs) == 30                # the last point only closes a period
    assert batch.at(0.0) is batch.refs[0]
    assert batch.at(-0.5) is batch.refs[0]
    assert batch.at(0.0125) is batch.refs[12]
    assert batch.at(1.0) is batch.refs[-1]
    assert batch.refs[12].r == refs[12].r and batch.refs[12].rdd == refs[12].rdd


def test_batch_jerk_is_the_shapers_and_zero_across_a_jump():
    # the shaper's jerk is constant over each period: the batch recovers it exactly
    refs = _shaped(40)
    batch = ReferenceBatch.from_points([x.r for x in refs], [x.rd for x in refs],
                                       [x.rdd for x in refs], H)
    expected = np.diff([x.rdd for x in refs]) / H
    assert [x.rddd for x in batch.refs] == pytest.approx(expected, abs=1e-6)
    assert max(abs(x.rddd) for x in batch.refs) == pytest.approx(1000.0, rel=1e-9)
    # a step reports zero derivatives at its jump: no spike (a Hermite segment would give
    # 60 * jump / h^3, about 1e9 rad/s^3 for 1 deg)
    step = make_signal('step', {'amplitude': math.radians(1.0), 'time': 0.0105})
    ref = step.evaluate(np.arange(31) * H)
    r = np.broadcast_to(ref.r, (31,))
    batch = ReferenceBatch.from_points(r, np.zeros(31), np.zeros(31), H)
    assert all(x.rddd == 0.0 for x in batch.refs)
    assert batch.at(0.0095).r == 0.0 and batch.at(0.0115).r == pytest.approx(math.radians(1))


def test_batch_jerk_of_a_sine_is_half_a_period_later():
    a, w = math.radians(1.0), 2 * math.pi * 5.0
    t = np.arange(31) * H
    batch = ReferenceBatch.from_points(a * np.sin(w * t), a * w * np.cos(w * t),
                                       -a * w * w * np.sin(w * t), H)
    half = -a * w ** 3 * np.cos(w * (t[:-1] + H / 2))
    assert [x.rddd for x in batch.refs] == pytest.approx(half, abs=1e-3 * a * w ** 3)


def test_batch_goes_stale_when_it_runs_out_and_never_before_the_timeout():
    one = ReferenceBatch((Reference(0.1),), H)
    assert not one.stale(0.0199, 0.02) and one.stale(0.0201, 0.02)
    refs = _shaped(31)
    batch = ReferenceBatch.from_points([x.r for x in refs], [x.rd for x in refs],
                                       [x.rdd for x in refs], H)
    assert not batch.stale(0.0289, 0.02) and batch.stale(0.0291, 0.02)
    assert not batch.stale(0.0499, 0.05) and batch.stale(0.0501, 0.05)


@pytest.mark.parametrize('bad', [
    {'r': [0.0], 'rd': [0.0], 'rdd': [0.0]},
    {'r': [0.0, 1.0], 'rd': [0.0], 'rdd': [0.0, 0.0]},
])
def test_batch_needs_two_points_of_each(bad):
    with pytest.raises(ValueError, match='>= 2 points'):
        ReferenceBatch.from_points(h=H, **bad)
    with pytest.raises(ValueError, match='>= 2 points'):
        encode_batch(0, bad['r'], bad['rd'], bad['rdd'])


def test_batch_message_round_trip_and_what_is_refused():
    refs = _shaped(11)
    r, rd, rdd = ([getattr(x, f) for x in refs] for f in ('r', 'rd', 'rdd'))
    msg = encode_batch(5_000_000_123, r, rd, rdd, joint='axis', step_ns=1_000_000)
    assert [ns_from_stamp(p.time_from_start) for p in msg.points] == \
        [i * 1_000_000 for i in range(11)]
    stamp, batch = decode_batch(msg)
    assert stamp == 5_000_000_123 and len(batch.refs) == 10 and batch.h == H
    assert [x.r for x in batch.refs] == r[:-1]
    # a consumer of single references reads its first point as the reference of the stamp
    _, first, kind = decode_reference(msg)
    assert kind == 'full' and first.r == r[0] and first.rd == rd[0]
    assert decode_batch(msg, joint='other')[1] is None
    uneven = encode_batch(0, r, rd, rdd)
    uneven.points[3].time_from_start.nanosec += 1
    assert decode_batch(uneven)[1] is None
    nan = encode_batch(0, r, rd, rdd)
    nan.points[4].velocities = [float('nan')]
    assert decode_batch(nan)[1] is None
    short = encode_batch(0, r, rd, rdd)
    short.points[2].accelerations = []
    assert decode_batch(short)[1] is None


def test_command_node_batch_parameters_are_checked_together():
    cfg = from_mapping(CommandNodeParams, {})
    assert (cfg.batch, cfg.batch_span) == (10, 30)
    with pytest.raises(ParameterError, match=r"'batch_span' = 5 .*>= 'batch' = 10"):
        from_mapping(CommandNodeParams, {'batch_span': 5})
    assert cfg.periods_per_message == 10
    # a position-only host sends one sample per period: the batch does not apply
    assert from_mapping(CommandNodeParams, {'position_only': True}).periods_per_message == 1
    with pytest.raises(ParameterError, match="'batch'"):
        from_mapping(CommandNodeParams, {'batch': 0})


def test_bag_spreads_batches_up_to_the_next_message():
    def row(r0):
        return {'_batch': [(i * 1_000_000, r0 + i, 0.0, 0.0) for i in range(5)]}
    # two batches of five samples, the second 3 periods after the first (its newer samples
    # replace the first one's prediction), then a single reference
    ts = [10_000_000, 13_000_000, 20_000_000]
    logs = [11, 14, 21]
    rows = [row(0.0), row(100.0), {'r': 7.0, 'rd': 0.0, 'rdd': 0.0}]
    t, log, out = _unbatch(ts[::-1], logs[::-1], rows[::-1])
    assert t == [10_000_000, 11_000_000, 12_000_000, 13_000_000, 14_000_000, 15_000_000,
                 16_000_000, 17_000_000, 20_000_000]
    assert [x['r'] for x in out] == [0.0, 1.0, 2.0, 100.0, 101.0, 102.0, 103.0, 104.0, 7.0]
    assert log == [11, 11, 11, 14, 14, 14, 14, 14, 21]


def test_batch_sample_carries_the_period_forward_exactly_for_shaped_setpoints():
    refs = _shaped(41)
    batch = ReferenceBatch.from_points([x.r for x in refs], [x.rd for x in refs],
                                       [x.rdd for x in refs], H)
    for i in (0, 3, 17, 38):
        # the end of period i is the next point: the shaper's jerk is constant over it
        end = batch.sample((i + 1) * H - 1e-12)
        nxt = refs[i + 1]
        assert end.r == pytest.approx(nxt.r, abs=1e-12)
        assert end.rd == pytest.approx(nxt.rd, abs=1e-9)
        assert end.rdd == pytest.approx(nxt.rdd, abs=1e-6)
        # at the period's start it is the sample itself
        assert batch.sample(i * H) == batch.refs[i]
    # held at both ends, as at()
    assert batch.sample(-1.0) is batch.refs[0] and batch.sample(1.0) is batch.refs[-1]


def test_batch_sample_between_periods_is_closer_to_a_sine_than_the_period_sample():
    w = 2 * math.pi * 5.0
    t = np.arange(31) * H
    a = math.radians(1.0)
    batch = ReferenceBatch.from_points(a * np.sin(w * t), a * w * np.cos(w * t),
                                       -a * w * w * np.sin(w * t), H)
    tau = 10.7 * H
    exact = a * math.sin(w * tau)
    assert abs(batch.sample(tau).r - exact) < 1e-3 * abs(batch.at(tau).r - exact)


def test_reference_time_takes_the_stamps_on_one_clock_and_arrival_on_two():
    ms = 1_000_000
    # one clock: a state stamped 7 ms after the batch, which arrived 4 ms ago
    assert reference_time(107 * ms, 100 * ms, 0.004) == (pytest.approx(0.007), True)
    # the stamps 5 s apart (another computer's clock): the time since arrival
    assert reference_time(5_107 * ms, 100 * ms, 0.004) == (0.004, False)
    assert reference_time(100 * ms, 5_100 * ms, 0.004) == (0.004, False)
    late = 0.007 + CLOCK_TOLERANCE + 0.001
    assert reference_time(107 * ms, 100 * ms, late)[1] is False


def test_batch_ahead_is_sample_at_each_later_period_up_to_its_end():
    refs = _shaped(31)
    batch = ReferenceBatch.from_points([x.r for x in refs], [x.rd for x in refs],
                                       [x.rdd for x in refs], H)
    tau = 7.4 * H
    ahead = batch.ahead(tau, 100)
    assert len(ahead.r) == 30 - 7                # up to the batch's last sample
    for i in (0, 5, 22):
        one = batch.sample(tau + i * H)
        assert ahead.r[i] == pytest.approx(one.r, abs=1e-15)
        assert ahead.rd[i] == pytest.approx(one.rd, abs=1e-12)
    assert len(batch.ahead(tau, 4).r) == 4
    assert batch.ahead(29.5 * H, 10) is None      # one sample left: nothing to preview
