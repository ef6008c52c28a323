"""PID baselines: the discrete law, anti-windup, filtered derivative, feed-forward gains."""

from dataclasses import replace

from ehservo_ros.core.controllers import PidController, PidFfParams, PidParams
from ehservo_ros.core.linear import linearize
from ehservo_ros.core.plant import Measurement
from ehservo_ros.core.plant_params import PlantParams
from ehservo_ros.core.reference import Reference
import pytest

PLANT = PlantParams()
DT = 1e-3
AT_REST = Measurement(angle=0.0, speed=0.0, torque=0.0)


def test_discrete_law_on_hand_numbers():
    p = replace(PidParams(), derivative_filter=0.0)
    c = PidController(p, PLANT, dt=DT)
    u1 = c.update(0.0, AT_REST, Reference(0.001))
    assert u1 == pytest.approx(410 * 0.001 + 30 * 0.001 * DT, rel=1e-12)  # no D on step 1
    u2 = c.update(DT, Measurement(0.0005, 0.0, 0.0), Reference(0.001))
    e2 = 0.0005
    expected = 410 * e2 + 30 * (0.001 + e2) * DT + 18.5 * (e2 - 0.001) / DT
    assert u2 == pytest.approx(expected, rel=1e-12)


def test_anti_windup_holds_the_integral_in_saturation():
    p = replace(PidParams(), kp=100.0, ki=1000.0, kd=0.0)
    c = PidController(p, PLANT, dt=DT)
    for k in range(500):  # 0.5 rad error: 50 V demanded, saturated throughout
        u = c.update(k * DT, AT_REST, Reference(0.5))
        assert u == 10.0
    assert c.integral == 0.0  # every step was saturated in the direction of e
    # the error reverses: the command leaves saturation at once (no wound-up integral)
    u = c.update(0.5, Measurement(0.52, 0.0, 0.0), Reference(0.5))
    assert u == pytest.approx(100 * -0.02 - 1000 * 0.02 * DT, rel=1e-12)


def test_integral_limit_bounds_the_integral_term():
    p = replace(PidParams(), kp=0.0, ki=1000.0, kd=0.0, integral_limit=2.0)
    c = PidController(p, PLANT, dt=DT)
    for k in range(100):
        u = c.update(k * DT, AT_REST, Reference(0.1))
    assert u == pytest.approx(2.0)
    assert c.integral == pytest.approx(2.0)


def test_derivative_filter_is_first_order():
    tau = 0.004
    p = replace(PidParams(), kp=0.0, ki=0.0, kd=1.0, derivative_source='speed',
                derivative_filter=tau)
    c = PidController(p, PLANT, dt=DT)
    outs = [c.update(k * DT, AT_REST, Reference(0.0, 1.0)) for k in range(3)]
    a = DT / (tau + DT)
    assert outs == pytest.approx([a, a + a * (1 - a), 1 - (1 - a) ** 3], rel=1e-12)


def test_feedforward_gains_are_the_model_inverse():
    lin = linearize(PLANT.hydraulics)
    p = replace(PidFfParams(), kp=0.0, ki=0.0, kd=0.0, friction_feedforward=False)
    c = PidController(p, PLANT, dt=DT)
    ref = Reference(0.0, 0.3, 20.0, -500.0)
    u = c.update(0.0, Measurement(0.0, 0.3, 0.0), ref)
    assert u == pytest.approx((lin.wh2 * 0.3 + lin.two_xi_wh * 20.0 - 500.0) / lin.b,
                              rel=1e-12)
    assert PidController(PidParams(), PLANT, dt=DT).kv == 0.0
