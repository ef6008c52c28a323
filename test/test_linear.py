"""The linearisation of the reference plant reproduces seed eq. 27 (reference sec. 2)."""

from ehservo_ros.core.linear import linearize
from ehservo_ros.core.plant_params import PlantParams
import pytest


def test_linearization_matches_seed_eq27():
    lin = linearize(PlantParams().hydraulics)
    assert lin.wh2 == pytest.approx(5852.0, rel=0.005)
    assert lin.two_xi_wh == pytest.approx(30.0, rel=0.005)
    assert lin.b == pytest.approx(13.49e3, rel=0.005)
    assert lin.wh_hz == pytest.approx(12.2, abs=0.05)
    assert lin.xi_h == pytest.approx(0.196, abs=0.001)
    assert lin.f(1.0, 0.0) == pytest.approx(-lin.wh2)
