"""The offline closed loop: per-step order, shapes, batch columns, slow-sine tracking."""

import math

from ehservo_ros.core.closed_loop import ClosedLoop, reference_at, simulate
from ehservo_ros.core.controllers import make_controller
from ehservo_ros.core.paramspec import ParameterError
from ehservo_ros.core.plant import PlantSimulator
from ehservo_ros.core.plant_params import PlantParams
from ehservo_ros.core.reference import Reference
from ehservo_ros.core.sweep import trajectory_state
import numpy as np
import pytest

PLANT = PlantParams()


class _Sine:
    """A local sine with exact derivatives (keeps this test independent of core.signals)."""

    def __init__(self, amplitude, frequency):
        self.a, self.w = amplitude, 2 * math.pi * frequency

    def evaluate(self, t):
        a, w = self.a, self.w
        return Reference(a * np.sin(w * t), a * w * np.cos(w * t), -a * w * w * np.sin(w * t),
                         -a * w ** 3 * np.cos(w * t))


def _fit(t, y, f):
    w = 2 * math.pi * f
    design = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    c = np.linalg.lstsq(design, y, rcond=None)[0]
    return math.hypot(c[0], c[1]), math.atan2(c[1], c[0])


def test_step_order_is_measure_control_then_plant():
    sig = _Sine(math.radians(1.0), 5.0)
    loop = ClosedLoop(PLANT, 'smc_plus', sig)
    plant = PlantSimulator(PLANT)
    ctl = make_controller('smc_plus', PLANT, dt=1e-3)
    for k in range(30):
        rec = loop.step()
        t = k * 1e-3
        meas = plant.measure()
        u = ctl.update(t, meas, sig.evaluate(t))
        assert rec.k == k and rec.t == t
        assert rec.u == u and rec.meas.angle == meas.angle
        np.testing.assert_array_equal(rec.x, plant.x)  # state before the step
        plant.step(u)
    np.testing.assert_array_equal(loop.plant.x, plant.x)


def test_result_shapes_and_batch_columns_match_single_runs():
    sigs = [_Sine(math.radians(1.0), f) for f in (3.0, 7.0)]
    res = simulate(PLANT, 'smc_paper', sigs, 0.05)
    assert res.t.shape == (50,) and res.x.shape == (2, 5, 50) and res.u.shape == (2, 50)
    assert res.t[1] == pytest.approx(1e-3)
    one = simulate(PLANT, 'smc_paper', sigs[1], 0.05)
    assert one.u.shape == (1, 50)
    # equal up to rounding (numpy vs math tanh in the friction model, amplified by the
    # stiff low-speed friction), not bit for bit
    np.testing.assert_allclose(res.u[1], one.u[0], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(res.theta[1], one.theta[0], rtol=1e-6, atol=1e-12)
    r = reference_at(sigs, 0.01)
    assert r.r.shape == (2,) and r.r[0] == sigs[0].evaluate(0.01).r


def test_closed_loop_tracks_a_slow_sine():
    f, amp = 2.0, math.radians(1.0)
    sig = _Sine(amp, f)
    # started on the reference's trajectory; from rest the paper gains' slow sliding mode
    # (root -1.4 1/s of e'' + 60 e' + 80 e) takes seconds to forget the start
    res = simulate(PLANT, 'smc_plus', sig, 1.5,
                   x0=trajectory_state(PLANT, sig.evaluate(0.0)))
    keep = res.t >= 0.5
    a_out, ph_out = _fit(res.t[keep], res.theta[0, keep], f)
    a_ref, ph_ref = _fit(res.t[keep], res.r[0, keep], f)
    assert abs(a_out / a_ref - 1) < 0.03
    assert abs(math.degrees(ph_out - ph_ref)) < 2.0
    assert np.max(np.abs(res.error[0, keep])) < 0.1 * amp
    # quantisation is on: the measured angle is on the 2^24 counts/rev grid
    q = 2 * math.pi / 2 ** 24
    np.testing.assert_allclose(res.angle / q, np.round(res.angle / q), atol=1e-6)


def test_bad_duration_and_dt_are_refused():
    with pytest.raises(ParameterError, match='duration'):
        simulate(PLANT, 'pid', _Sine(0.01, 1.0), 0.0)
    with pytest.raises(ParameterError, match='integrator.step'):
        simulate(PLANT, 'pid', _Sine(0.01, 1.0), 0.01, dt=-1.0)
