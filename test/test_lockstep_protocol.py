"""The plant station and the lockstep protocol, without ROS: an injected clock drives them."""

import math
from pathlib import Path

from ehservo_ros.core.lockstep import LockstepParams, LockstepProtocol, Phase, references_due
from ehservo_ros.core.plant import PlantSimulator
from ehservo_ros.core.plant_params import load_plant_params
from ehservo_ros.core.safety import SafetyParams
from ehservo_ros.core.station import PlantStation, stop_step

PLANT = load_plant_params(Path(__file__).resolve().parents[1] / 'config' / 'plant.yaml')


class Clock:
    """A wall clock the test moves by hand."""

    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


class Rig:
    """A protocol with every callback recorded."""

    def __init__(self, graph_ok=True, stop=None, **params):
        self.clock = Clock()
        self.station = PlantStation(PLANT, SafetyParams())
        self.published = []      # (k, clock)
        self.logs = []
        self.done = []
        self.ticker = []
        self.graph_ok = graph_ok
        defaults = {'start_delay': 0.3, 'resend_timeout': 1.0, 'command_grace': 5.0,
                    'resync_settle': 0.3, 'clock_every': 10, 'start_timeout': 10.0}
        self.params = LockstepParams(**{**defaults, **params})
        self.proto = LockstepProtocol(
            self.station, self.params, publish=lambda k, c: self.published.append((k, c)),
            graph=lambda: [('state subscriptions', 2 if self.graph_ok else 1, 2)],
            stop=stop, clock=self.clock, start_ticker=lambda: self.ticker.append('start'),
            stop_ticker=lambda: self.ticker.append('stop'), on_done=self.done.append,
            log=lambda level, text, throttle=0.0: self.logs.append((level, text)))

    def wait(self, seconds, poll=0.02):
        """Let ``seconds`` of wall time pass, polling every timer as the node would."""
        end = self.clock.now + seconds
        while self.clock.now < end:
            self.clock.now += poll
            self.proto.poll_gate()
            self.proto.poll_resend()
            self.proto.poll_coast()

    def start(self):
        self.wait(0.4)
        assert self.proto.phase is Phase.STEPPING


def test_gate_waits_for_the_graph_then_for_start_delay():
    rig = Rig(graph_ok=False)
    rig.wait(2.0)
    assert rig.published == [] and rig.proto.phase is Phase.GATE
    rig.graph_ok = True
    rig.wait(0.25)
    assert rig.published == []          # complete, not settled yet
    rig.wait(0.1)
    assert rig.published == [(0, True)] and rig.proto.started


def test_gate_times_out_naming_what_is_missing():
    rig = Rig(graph_ok=False, start_timeout=3.0)
    rig.wait(3.1)
    assert rig.done == [1] and rig.proto.finished and rig.published == []
    assert any(level == 'error' and 'state subscriptions 1/2' in text
               for level, text in rig.logs)


def test_one_command_one_step_and_a_second_command_is_refused():
    rig = Rig()
    rig.start()
    rig.proto.command(1.0)
    assert rig.station.k == 1 and rig.published[-1] == (1, False) and rig.station.u == 1.0
    rig.proto.command(5.0)              # the answer to the state of step 1
    assert rig.station.k == 2
    rig.proto.command(7.0)
    assert rig.station.k == 3
    # a second command for the state of step 3: refused, the first one stays
    before = (rig.station.k, len(rig.published))
    rig.proto.stats.rejected = 0
    rig.proto._waiting_since = None     # the state of step 3 was already answered
    rig.proto.command(2.0)
    assert (rig.station.k, len(rig.published)) == before and rig.proto.stats.rejected == 1
    assert rig.station.u == 7.0


def test_a_command_before_the_gate_opens_does_not_step():
    rig = Rig(graph_ok=False)
    rig.proto.command(3.0)
    assert rig.station.k == 0 and rig.published == [] and rig.station.u == 0.0


def test_an_unusable_command_answers_the_state_with_the_last_valid_one():
    rig = Rig()
    rig.start()
    rig.proto.command(2.0)
    rig.proto.command(float('nan'))
    assert rig.station.k == 2 and rig.station.u == 2.0
    assert rig.station.inputs.counts['non_finite'] == 1
    rig.proto.command(1e6)              # absurd: refused too
    assert rig.station.k == 3 and rig.station.u == 2.0 and rig.station.inputs.rejected == 2


def test_clock_at_every_nth_step_and_at_stop():
    rig = Rig(stop=25)
    rig.start()
    for _ in range(25):
        rig.proto.command(0.0)
    clocks = [k for k, c in rig.published if c]
    assert clocks == [0, 10, 20, 25]
    assert rig.done == [0] and rig.proto.finished
    rig.proto.command(0.0)              # the answer to the last state changes nothing
    assert rig.station.k == 25
    assert stop_step(0.025, 0.001) == 25 and stop_step(0.0, 0.001) is None


def test_resend_republishes_the_same_step_after_the_timeout():
    rig = Rig(resend_timeout=1.0)
    rig.start()
    rig.proto.command(0.5)
    rig.wait(0.95)
    assert rig.proto.resends == 0
    rig.wait(0.2)
    assert rig.proto.resends == 1 and rig.published[-1] == (1, True)
    rig.wait(1.1)
    assert rig.proto.resends == 2 and rig.station.k == 1
    rig.proto.command(0.5)              # the restarted controller answers: one step
    assert rig.station.k == 2 and rig.published[-1] == (2, False)


def test_coast_after_the_grace_then_resync_with_the_newest_answer():
    rig = Rig(command_grace=2.0, resend_timeout=0.0)
    rig.start()
    rig.proto.command(3.0)
    rig.wait(2.1)
    assert rig.proto.phase is Phase.COASTING and rig.ticker == ['start']
    assert rig.station.watchdog.expired and rig.station.applied() == 0.0
    for _ in range(5):
        rig.proto.coast_tick()
    assert rig.station.k == 6 and rig.proto.missing_commands == 5
    assert [k for k, _ in rig.published[-5:]] == [2, 3, 4, 5, 6]
    # the controller is back: answers to the coasting states arrive, the newest wins
    rig.proto.command(float('inf'))     # unusable: ignored while coasting
    assert rig.proto.phase is Phase.COASTING
    rig.proto.command(1.0)
    assert rig.proto.phase is Phase.RESYNC and rig.ticker == ['start', 'stop']
    rig.proto.coast_tick()              # a tick already queued does not step
    rig.proto.command(1.5)
    assert rig.proto.resync_discarded == 1 and rig.station.k == 6
    rig.wait(0.35)
    assert rig.proto.phase is Phase.STEPPING and rig.station.k == 7
    assert rig.station.u == 1.5 and not rig.station.watchdog.expired
    assert rig.proto.coasts == 1 and rig.published[-1] == (7, False)
    rig.proto.command(0.0)
    assert rig.station.k == 8


def test_restarted_controller_during_resend_resumes_deterministically():
    # the restart case of test_faults_lockstep, on the protocol alone: the controller dies
    # with a state unanswered, comes back after a while; lockstep goes on from that state,
    # every step published once in order, nothing skipped, whatever the timing
    for gap in (0.5, 1.5, 4.0, 4.99, 5.2, 9.0):
        rig = Rig(command_grace=5.0, resend_timeout=1.0)
        rig.start()
        for _ in range(10):
            rig.proto.command(0.1)
        rig.wait(gap)
        coasted = rig.proto.phase is Phase.COASTING
        assert coasted == (gap > 5.0), gap
        if coasted:
            for _ in range(3):
                rig.proto.coast_tick()
        rig.proto.command(0.2)          # the first answer of the new controller
        rig.wait(0.4)
        assert rig.proto.phase is Phase.STEPPING, gap
        k = rig.station.k
        rig.proto.command(0.3)
        assert rig.station.k == k + 1, gap
        steps = sorted({k for k, _ in rig.published})
        assert steps == list(range(k + 2)), gap


def test_station_trips_restart_from_rest_and_reset_fault():
    station = PlantStation(PLANT, SafetyParams())
    station.hold(1.0)
    for _ in range(5):
        station.advance()
    station.sim.x[3] = float('nan')
    station.advance()
    assert station.trips.fault.kind == 'non_finite_state'
    assert station.finite() and station.applied() == 0.0
    assert station.reset_fault().kind == 'non_finite_state'
    assert not station.trips.tripped and station.u == 0.0
    assert station.status()['fault'] == 'none' and station.status()['step'] == 6


def test_station_watchdog_nulls_the_valve_after_the_timeout():
    station = PlantStation(PLANT, SafetyParams(cmd_timeout_steps=3))
    assert station.take(2.0).accepted
    station.hold(2.0)
    for _ in range(3):
        station.advance()
    assert station.watchdog.expired and station.applied() == 0.0
    assert station.take(2.0).accepted and not station.watchdog.expired
    assert station.take(50.0).reason == 'clamped'


def test_protocol_loop_equals_the_offline_plant_bit_for_bit():
    # the station under the protocol steps exactly the simulator the offline loop steps
    rig = Rig(stop=50)
    rig.start()
    reference = PlantSimulator(PLANT)
    for k in range(50):
        u = 2.0 * math.sin(0.3 * k)
        rig.proto.command(u)
        reference.step(u)
        assert (rig.station.sim.x == reference.x).all()
    assert rig.done == [0]


def test_references_due_from_step_zero_and_never_before_the_clock():
    # a normal start: before the first /clock the first lookahead steps, then in step
    assert references_due(0, None, 50) == range(0, 51)
    assert references_due(51, 0, 50) == range(51, 51)
    assert references_due(51, 10, 50) == range(51, 61)
    # a command node restarted while the plant is at step 5000: 0..50 went out before its
    # first /clock (the controller refuses them as old); then only from step 5000 on, not
    # the 4950 references in between, which the plant can never use
    assert references_due(51, 5000, 50) == range(5000, 5051)
    assert references_due(5051, 5010, 50) == range(5051, 5061)
