"""The real-time loop's helpers: pairing commands with states, SCHED_FIFO scheduling."""

import json
import os
import subprocess
import sys

from ehservo_ros.nodes.loopstats import AnswerTracker
from ehservo_ros.nodes.rtsched import apply_scheduling, PRIORITY_MAX, process_threads
import pytest

MS = 1e-3
NS = 1_000_000


def _publish(tracker, k):
    """State k published at k ms (perf and system clocks on the same scale here)."""
    tracker.published(k * MS, k * NS)


def test_in_order_answers_give_their_own_latency():
    tr = AnswerTracker()
    for k in range(5):
        _publish(tr, k)
        assert tr.answer(k * MS + 0.3 * MS, source_ns=k * NS + 250_000, seq=k + 1) == \
            pytest.approx(0.3 * MS)
    assert not tr.pending
    assert (tr.lost, tr.unpaired, tr.dropped) == (0, 0, 0)


def test_a_late_answer_pairs_with_its_own_state_not_the_newest():
    tr = AnswerTracker()
    _publish(tr, 0)
    assert tr.answer(0.3 * MS, source_ns=200_000, seq=1) is not None
    _publish(tr, 1)
    _publish(tr, 2)  # the answer to 1 is late
    assert tr.answer(2.2 * MS, source_ns=2_100_000, seq=2) == pytest.approx(1.2 * MS)
    assert tr.pending
    assert tr.answer(2.5 * MS, source_ns=2_400_000, seq=3) == pytest.approx(0.5 * MS)
    assert not tr.pending


def test_a_mispaired_first_command_heals_at_the_next_prompt_answer():
    tr = AnswerTracker()
    _publish(tr, 0)
    _publish(tr, 1)
    # the first command is the late answer to 0: taken for the newest state before it, 1
    assert tr.answer(1.1 * MS, source_ns=1_050_000, seq=1) == pytest.approx(0.1 * MS)
    # the answer to 1, published before state 2: no waiting state is its own
    _publish(tr, 2)
    assert tr.answer(2.0 * MS, source_ns=1_400_000, seq=2) is None
    assert tr.unpaired == 1
    assert tr.answer(2.3 * MS, source_ns=2_200_000, seq=3) == pytest.approx(0.3 * MS)
    assert not tr.pending


def test_a_sequence_gap_drops_the_states_whose_answers_were_lost():
    tr = AnswerTracker()
    _publish(tr, 0)
    assert tr.answer(0.3 * MS, source_ns=200_000, seq=1) is not None
    for k in (1, 2, 3):
        _publish(tr, k)
    # the answers to 1 and 2 (seq 2, 3) never arrive; seq 4 answers state 3
    assert tr.answer(3.3 * MS, source_ns=3_200_000, seq=4) == pytest.approx(0.3 * MS)
    assert tr.lost == 2
    assert not tr.pending


def test_a_command_older_than_every_waiting_state_pairs_with_none():
    tr = AnswerTracker()
    _publish(tr, 5)
    assert tr.answer(5.1 * MS, source_ns=4_900_000, seq=1) is None
    assert tr.unpaired == 1
    assert tr.pending


def test_a_restarted_controller_answers_the_newest_state_before_its_first_command():
    tr = AnswerTracker()
    _publish(tr, 0)
    assert tr.answer(0.3 * MS, source_ns=200_000, seq=7) is not None
    for k in range(1, 6):  # the controller is dead for these
        _publish(tr, k)
    # a new publisher: its sequence restarts; it heard state 5 first
    assert tr.answer(5.4 * MS, source_ns=5_300_000, seq=1) == pytest.approx(0.4 * MS)
    assert tr.dropped == 4
    assert not tr.pending


def test_without_message_info_the_pairing_is_by_order():
    tr = AnswerTracker()
    _publish(tr, 0)
    _publish(tr, 1)
    assert tr.answer(1.1 * MS) == pytest.approx(1.1 * MS)
    assert tr.answer(1.2 * MS) == pytest.approx(0.2 * MS)
    assert tr.answer(1.3 * MS) is None


def child_json(code):
    """Run ``code`` in a child Python; return the JSON of its last line."""
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60, check=True, env=dict(os.environ)).stdout
    return json.loads(out.strip().splitlines()[-1])


def test_no_priority_changes_nothing():
    before = os.sched_getscheduler(0)
    assert apply_scheduling(0) == []
    assert os.sched_getscheduler(0) == before
    assert os.getpid() in process_threads()
    assert 1 <= PRIORITY_MAX <= 99


def test_a_priority_reaches_every_thread_or_says_why():
    # in a child: the test process keeps its own scheduling
    code = (
        'import json, os, threading, time\n'
        'from ehservo_ros.nodes.rtsched import apply_scheduling, process_threads\n'
        'ev = threading.Event()\n'
        't = threading.Thread(target=ev.wait); t.start()\n'
        'problems = apply_scheduling(10)\n'
        'pol = {tid: os.sched_getscheduler(tid) for tid in process_threads()}\n'
        'ev.set(); t.join()\n'
        'print(json.dumps({"problems": problems, "policies": list(pol.values()),'
        ' "fifo": os.SCHED_FIFO}))\n'
    )
    got = child_json(code)
    assert len(got['policies']) >= 2
    if got['problems']:
        assert 'not permitted' in got['problems'][0] or 'normal priority' in got['problems'][0]
        assert got['fifo'] not in got['policies']
    else:
        assert set(got['policies']) == {got['fifo']}


def test_a_slice_reaches_every_thread_at_normal_priority_or_says_why():
    # in a child: the test process keeps its own slice
    code = (
        'import json, os, threading\n'
        'from ehservo_ros.nodes.rtsched import apply_slice, get_slice, process_threads\n'
        'ev = threading.Event()\n'
        't = threading.Thread(target=ev.wait); t.start()\n'
        'before = get_slice()\n'
        'problems = apply_slice(250.0)\n'
        'got = {tid: (os.sched_getscheduler(tid), get_slice(tid)) for tid in process_threads()}\n'
        'ev.set(); t.join()\n'
        'print(json.dumps({"problems": problems, "before": before,'
        ' "got": list(got.values()), "other": os.SCHED_OTHER, "nice": os.nice(0)}))\n'
    )
    got = child_json(code)
    assert len(got['got']) >= 2
    assert all(policy == got['other'] for policy, _ in got['got'])   # still time-sharing
    assert got['nice'] == os.nice(0)
    if got['problems']:
        assert 'default slice stays' in got['problems'][0] or 'not available' in \
            got['problems'][0]
    else:
        assert got['before'] != 250.0
        assert all(slice_us == 250.0 for _, slice_us in got['got'])


def test_a_slice_the_kernel_would_refuse_is_a_parameter_error():
    from ehservo_ros.core.paramspec import from_mapping, ParameterError
    from ehservo_ros.nodes.common import LoopNodeParams
    assert from_mapping(LoopNodeParams, {'sched_slice_us': 0.0}).sched_slice_us == 0.0
    assert from_mapping(LoopNodeParams, {'sched_slice_us': 100.0}).sched_slice_us == 100.0
    with pytest.raises(ParameterError, match=r"'node.sched_slice_us' = 50.0 .*100 <= value"):
        from_mapping(LoopNodeParams, {'sched_slice_us': 50.0}, prefix='node.')
