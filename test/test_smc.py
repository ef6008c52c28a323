"""The SMC law of seed eq. 28, 21, 31 term by term, and what each option changes."""

from dataclasses import replace

from ehservo_ros.core.controllers import SlidingModeController, SmcParams, SmcPlusParams
from ehservo_ros.core.friction import friction_torque
from ehservo_ros.core.plant import Measurement
from ehservo_ros.core.plant_params import PlantParams
from ehservo_ros.core.reference import Reference
import numpy as np
import pytest

PLANT = PlantParams()
H = PLANT.hydraulics
DT = 1e-3
PAPER_NO_FF = replace(SmcParams(), friction_feedforward=False)
# a state a little behind a moving reference (SI units)
MEAS = Measurement(angle=0.0100, speed=0.50, torque=H.displacement * 2.0e6)
REF = Reference(r=0.0110, rd=0.52, rdd=30.0, rddd=-400.0)


def hand_eq31(p, meas, ref, x_state):
    """Seed eq. 31 written out with the numbers of reference-plant.md sec. 2."""
    wh2 = 4 * H.bulk_modulus * (H.displacement ** 2 + H.leakage * H.viscous_damping) / (
        H.oil_volume * H.inertia)
    two_xi_wh = 4 * H.bulk_modulus * H.leakage / H.oil_volume + H.viscous_damping / H.inertia
    kq = H.rated_flow * np.sqrt(H.supply_pressure / H.rated_pressure_drop) * H.amplifier_gain \
        / H.rated_current
    b = 4 * H.bulk_modulus * H.displacement * kq / (H.oil_volume * H.inertia)
    assert wh2 == pytest.approx(5852, rel=1e-3) and two_xi_wh == pytest.approx(30, rel=1e-2)
    x1, x2 = meas.angle, meas.speed
    x3 = (meas.torque - H.viscous_damping * x2 - friction_torque(x2, PLANT.friction)) \
        / H.inertia
    e, ed, edd = ref.r - x1, ref.rd - x2, ref.rdd - x3
    s = p.c1 * e + p.c2 * ed + edd
    f = -wh2 * x2 - two_xi_wh * x3
    x = x1 if x_state == 'angle' else e
    return s, (p.c1 * ed + p.c2 * edd + ref.rddd - f + p.k1 * abs(s) ** p.alpha * np.sign(s)
               + p.k2 * abs(x) / (abs(x) + 1) * np.sign(s)) / b


def test_paper_law_is_eq31_term_by_term():
    c = SlidingModeController(PAPER_NO_FF, PLANT, dt=DT)
    terms = c.terms(0.0, MEAS, REF)
    s, u = hand_eq31(PAPER_NO_FF, MEAS, REF, 'angle')
    assert terms.s == pytest.approx(s, rel=1e-12)
    assert terms.u_unsat == pytest.approx(u, rel=1e-10)
    assert abs(u) < H.command_limit  # the check is on the unsaturated law
    assert terms.u == pytest.approx(u, rel=1e-10)


def test_switching_state_error_uses_e_in_the_variable_speed_term():
    p = replace(PAPER_NO_FF, switching_state='error')
    c = SlidingModeController(p, PLANT, dt=DT)
    s, u = hand_eq31(p, MEAS, REF, 'error')
    assert c.terms(0.0, MEAS, REF).u_unsat == pytest.approx(u, rel=1e-10)
    _, u_angle = hand_eq31(p, MEAS, REF, 'angle')
    assert u != pytest.approx(u_angle, rel=1e-9)


def test_boundary_layer_and_clamp_change_only_the_reaching_term():
    base = SlidingModeController(PAPER_NO_FF, PLANT, dt=DT).terms(0.0, MEAS, REF)
    s = base.s
    phi = 4.0 * abs(s)
    sat = SlidingModeController(replace(PAPER_NO_FF, switching='saturation',
                                        boundary_layer=phi), PLANT, dt=DT).terms(0.0, MEAS, REF)
    x = abs(MEAS.angle)
    p = PAPER_NO_FF
    assert sat.reach == pytest.approx((p.k1 * abs(s) ** p.alpha + p.k2 * x / (x + 1))
                                      * s / phi, rel=1e-12)
    assert sat.u_ff == base.u_ff
    clamp = 0.5 * abs(s)
    cl = SlidingModeController(replace(PAPER_NO_FF, reaching_clamp=clamp), PLANT,
                               dt=DT).terms(0.0, MEAS, REF)
    assert cl.reach == pytest.approx((p.k1 * clamp ** p.alpha + p.k2 * x / (x + 1))
                                     * np.sign(s), rel=1e-12)


def test_orifice_compensation_divides_by_the_orifice_factor():
    p = replace(PAPER_NO_FF, orifice_compensation=True)
    base = SlidingModeController(PAPER_NO_FF, PLANT, dt=DT).terms(0.0, MEAS, REF)
    comp = SlidingModeController(p, PLANT, dt=DT).terms(0.0, MEAS, REF)
    p_meas = MEAS.torque / H.displacement
    g_fb = np.sqrt((H.supply_pressure - np.sign(base.u_fb) * p_meas) / H.supply_pressure)
    assert comp.u_fb == pytest.approx(base.u_fb / g_fb, rel=1e-12)
    p_ref = (H.inertia * REF.rdd + H.viscous_damping * REF.rd) / H.displacement
    g_ff = np.sqrt((H.supply_pressure - np.sign(base.u_ff) * p_ref) / H.supply_pressure)
    assert comp.u_ff == pytest.approx(base.u_ff / g_ff, rel=1e-12)


def test_lead_extrapolates_the_feedforward_reference():
    p = replace(PAPER_NO_FF, zoh_lead=True, valve_compensation=True)
    c = SlidingModeController(p, PLANT, dt=DT)
    tau = DT / 2 + 2 * H.valve_damping / H.valve_natural_frequency
    first = c.terms(0.0, MEAS, REF)  # no previous jerk: fourth derivative taken as 0
    lead = Reference(0.0, REF.rd + tau * REF.rdd + tau ** 2 / 2 * REF.rddd,
                     REF.rdd + tau * REF.rddd, REF.rddd)
    q, _ = c.model.linear_flow(lead.rd, lead.rdd, lead.rddd)
    assert first.u_ff == pytest.approx(q / c.model.kq, rel=1e-12)
    base = SlidingModeController(PAPER_NO_FF, PLANT, dt=DT).terms(0.0, MEAS, REF)
    assert first.u_fb == pytest.approx(base.u_fb, rel=1e-12)


def test_friction_feedforward_adds_the_converted_friction():
    on = SlidingModeController(SmcParams(), PLANT, dt=DT).terms(0.0, MEAS, REF)
    off = SlidingModeController(PAPER_NO_FF, PLANT, dt=DT).terms(0.0, MEAS, REF)
    c = SlidingModeController(SmcParams(), PLANT, dt=DT)
    v1 = REF.rd + DT * REF.rdd + DT ** 2 / 2 * REF.rddd
    qf, _ = c.model.friction_flow(REF.rd, v1, DT)
    assert on.u_ff - off.u_ff == pytest.approx(qf / c.model.kq, rel=1e-9)


def test_batch_equals_scalar_columns():
    n = 4
    rng = np.random.default_rng(3)
    angle = 0.01 + 1e-3 * rng.standard_normal(n)
    meas = Measurement(angle, 0.5 + 0.1 * rng.standard_normal(n), np.full(n, MEAS.torque))
    ref = Reference(np.full(n, REF.r), np.full(n, REF.rd), np.full(n, REF.rdd),
                    np.full(n, REF.rddd))
    batch = SlidingModeController(SmcPlusParams(), PLANT, dt=DT, batch=n)
    ub = batch.update(0.0, meas, ref)
    for i in range(n):
        one = SlidingModeController(SmcPlusParams(), PLANT, dt=DT)
        ui = one.update(0.0, Measurement(angle[i], meas.speed[i], meas.torque[i]), REF)
        assert ub[i] == pytest.approx(ui, rel=1e-12)


def test_scalar_helpers_match_numpy_on_floats():
    from ehservo_ros.core.controllers.model import clip, sign
    values = [-3.5, -0.0, 0.0, 1e-300, 2.0, float('inf'), float('-inf'), float('nan')]
    for v in values:
        assert np.array_equal(sign(v), np.sign(v), equal_nan=True), v
        assert np.array_equal(clip(v, -1.0, 1.0), np.clip(v, -1.0, 1.0), equal_nan=True), v
    arr = np.array(values)
    assert np.array_equal(sign(arr), np.sign(arr), equal_nan=True)
    assert np.array_equal(clip(arr, -1.0, 1.0), np.clip(arr, -1.0, 1.0), equal_nan=True)
