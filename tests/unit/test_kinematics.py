"""Kinematics (docs/controllers.md §2): inverse/forward with radius multipliers, wheel 1 = right."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wmr_drive.core.angles import unwrap_delta, unwrap_near, wrap_to_pi
from wmr_drive.core.kinematics import DiffDriveGeometry

PAPER = DiffDriveGeometry(0.11, 0.32)  # Table I: R = 0.11 m, l_a = 0.32 m


def test_forward_speed_gives_equal_wheel_speeds_of_v_over_r() -> None:
    right, left = PAPER.inverse(0.11, 0.0)
    assert right == pytest.approx(1.0, abs=1e-15)  # 0.11 / 0.11
    assert left == pytest.approx(1.0, abs=1e-15)


def test_ccw_turn_in_place_spins_the_right_wheel_forward() -> None:
    right, left = PAPER.inverse(0.0, 1.0)
    assert right == pytest.approx(0.32 / 0.11, rel=1e-15)  # +l_a omega / R (eq. 4, wheel 1 = right)
    assert left == pytest.approx(-0.32 / 0.11, rel=1e-15)


def test_radius_multipliers_scale_each_wheel_separately() -> None:
    geo = DiffDriveGeometry(0.11, 0.32, right_radius_multiplier=0.5, left_radius_multiplier=2.0)
    right, left = geo.inverse(0.11, 0.0)
    assert right == pytest.approx(2.0, rel=1e-15)  # 0.11 / (0.5 * 0.11)
    assert left == pytest.approx(0.5, rel=1e-15)  # 0.11 / (2.0 * 0.11)
    v, omega = geo.forward(2.0, 0.5)
    assert v == pytest.approx(0.11, rel=1e-15)  # (0.055*2 + 0.22*0.5) / 2
    assert omega == pytest.approx(0.0, abs=1e-15)


def test_forward_of_inverse_round_trips_to_1e_12() -> None:
    rng = np.random.default_rng(1)
    for _ in range(500):
        geo = DiffDriveGeometry(
            float(rng.uniform(0.01, 1.0)),
            float(rng.uniform(0.05, 2.0)),
            float(rng.uniform(0.5, 1.5)),
            float(rng.uniform(0.5, 1.5)),
        )
        v, omega = float(rng.uniform(-3, 3)), float(rng.uniform(-6, 6))
        v2, omega2 = geo.forward(*geo.inverse(v, omega))
        assert abs(v2 - v) < 1e-12
        assert abs(omega2 - omega) < 1e-12
        right, left = float(rng.uniform(-50, 50)), float(rng.uniform(-50, 50))
        r2, l2 = geo.inverse(*geo.forward(right, left))
        assert abs(r2 - right) < 1e-12
        assert abs(l2 - left) < 1e-12


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"wheel_radius_m": 0.0, "track_half_width_m": 0.32}, "wheel_radius_m"),
        ({"wheel_radius_m": 0.11, "track_half_width_m": math.nan}, "track_half_width_m"),
        ({"wheel_radius_m": 0.11, "track_half_width_m": 0.32, "right_radius_multiplier": -1}, "right_radius"),
        ({"wheel_radius_m": 0.11, "track_half_width_m": 0.32, "left_radius_multiplier": math.inf}, "left_radius"),
    ],
)
def test_invalid_geometry_is_rejected_naming_the_field(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(ValueError, match=field):
        DiffDriveGeometry(**kwargs)


def test_wrap_to_pi_maps_to_the_half_open_interval_minus_pi_to_pi() -> None:
    assert wrap_to_pi(math.pi) == math.pi
    assert wrap_to_pi(-math.pi) == math.pi  # -pi is excluded, folded to +pi
    assert wrap_to_pi(3 * math.pi) == pytest.approx(math.pi)
    assert wrap_to_pi(6.0) == pytest.approx(6.0 - 2 * math.pi)  # -0.2832
    assert wrap_to_pi(-0.5) == -0.5


def test_unwrap_near_picks_the_branch_closest_to_the_reference() -> None:
    assert unwrap_near(0.1, 2 * math.pi) == pytest.approx(2 * math.pi + 0.1)
    assert unwrap_near(math.pi - 0.1, -math.pi) == pytest.approx(-math.pi - 0.1)


def test_unwrap_delta_takes_the_short_way_across_the_wrap() -> None:
    period = 2**32
    assert unwrap_delta(5, period - 3, period) == 8  # 3 counts to the wrap, 5 after it
    assert unwrap_delta(period - 3, 5, period) == -8
    assert unwrap_delta(100, 40, period) == 60
    assert unwrap_delta(0.25, 0.75, 1.0) == -0.5  # exactly half a period: the negative side
    with pytest.raises(ValueError, match="period"):
        unwrap_delta(1.0, 0.0, 0.0)
