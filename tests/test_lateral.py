"""Quintic lateral profiles: boundary conditions and bounds."""

import numpy as np
import pytest

from highway_lc.vehicle.lateral import QuinticProfile, plan_lateral


@pytest.mark.parametrize(
    "y0, v0, a0, y1, T", [(0, 0, 0, 3.75, 4.0), (1.5, 1.2, -0.4, 0.0, 3.0), (2.0, -0.8, 0.9, 3.75, 2.5)]
)
def test_boundary_conditions(y0, v0, a0, y1, T):
    p = QuinticProfile.between(10.0, T, y0, v0, a0, y1)
    y, v, a, _ = p.state(10.0)
    assert (y, v, a) == pytest.approx((y0, v0, a0))
    # Just before the end, and after it: at rest on the target.
    y, v, a, _ = p.state(10.0 + T - 1e-9)
    assert (y, v, a) == pytest.approx((y1, 0.0, 0.0), abs=1e-6)
    assert p.state(10.0 + T + 5.0) == (pytest.approx(y1), 0.0, 0.0, 0.0)


def test_full_change_peaks_match_the_closed_form():
    p = QuinticProfile.between(0.0, 4.0, 0.0, 0.0, 0.0, 3.75)
    acc, jerk = p.peaks()
    assert acc == pytest.approx(10 / np.sqrt(3) * 3.75 / 16, rel=1e-2)  # 5.77 W / T^2
    assert jerk == pytest.approx(60 * 3.75 / 64, rel=1e-6)


def test_plan_stretches_duration_to_respect_bounds():
    # Reversing at full lateral speed in 1 s would exceed the bounds: the plan takes longer.
    p = plan_lateral(0.0, 1.875, 1.76, 0.0, 0.0, 1.0, max_acceleration=2.0, max_jerk=5.0)
    acc, jerk = p.peaks()
    assert p.duration > 1.0 and acc <= 2.0 + 1e-9 and jerk <= 5.0 + 1e-9


def test_plan_keeps_nominal_duration_when_feasible():
    p = plan_lateral(0.0, 0.0, 0.0, 0.0, 3.75, 4.0, max_acceleration=2.0, max_jerk=5.0)
    assert p.duration == pytest.approx(4.0)
