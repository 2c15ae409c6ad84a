"""Dead reckoning (docs/controllers.md §3): trapezoidal update, seeding, reset, counter unwrapping."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from sim_bus.plant import Plant, WheelParams
from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.core.odometry import Odometry, UnwrappedCounter

R, LA = 0.11, 0.32
GEO = DiffDriveGeometry(R, LA)


def test_first_update_seeds_without_a_jump_whatever_the_encoders_read() -> None:
    odo = Odometry(GEO, 1.0, 2.0, 0.5)
    assert not odo.seeded
    odo.update(1234.5, -987.0)
    assert odo.seeded
    assert odo.pose == (1.0, 2.0, 0.5)


def test_straight_step_is_split_over_two_periods_by_the_trapezoid() -> None:
    odo = Odometry(GEO)
    odo.update(0.0, 0.0)
    odo.update(1.0, 1.0)  # s_1 = R * 1 rad = 0.11 m
    assert odo.x_m == pytest.approx(0.055, abs=1e-15)  # (s_0 + s_1) / 2 with s_0 = 0
    odo.update(1.0, 1.0)  # no motion: s_2 = 0
    assert odo.x_m == pytest.approx(0.11, abs=1e-15)  # (s_1 + s_2) / 2 more: the full 0.11 m
    assert odo.y_m == 0.0
    assert odo.theta_rad == 0.0


def test_turn_in_place_adds_the_trapezoid_of_heading_increments() -> None:
    odo = Odometry(GEO)
    odo.update(0.0, 0.0)
    odo.update(1.0, -1.0)  # a_1 = (R + R) / (2 l_a) = 0.34375 rad
    assert odo.theta_rad == pytest.approx(0.171875, abs=1e-15)  # a_1 / 2
    odo.update(1.0, -1.0)
    assert odo.theta_rad == pytest.approx(0.34375, abs=1e-15)
    assert (odo.x_m, odo.y_m) == (0.0, 0.0)  # s = 0: no translation


def test_right_wheel_ahead_turns_counter_clockwise() -> None:
    odo = Odometry(GEO)
    odo.update(0.0, 0.0)
    odo.update(2.0, 1.0)
    assert odo.theta_rad > 0.0  # wheel 1 = right (docs/controllers.md §1): CCW positive


def test_heading_is_unwrapped_past_pi() -> None:
    odo = Odometry(GEO)
    odo.update(0.0, 0.0)
    step = math.pi * LA / R / 10  # a = pi/10 per period with opposite wheels
    for i in range(1, 32):
        odo.update(i * step, -i * step)
    odo.update(31 * step, -31 * step)  # stop: the trapezoid catches up
    assert odo.theta_rad == pytest.approx(31 * math.pi / 10, rel=1e-12)  # 9.74 rad, not wrapped


def test_reset_sets_the_pose_and_keeps_the_encoder_seed() -> None:
    odo = Odometry(GEO)
    odo.update(5.0, 5.0)
    odo.reset(3.0, -1.0, math.pi / 2)
    odo.update(6.0, 6.0)
    odo.update(6.0, 6.0)
    assert odo.x_m == pytest.approx(3.0, abs=1e-15)
    assert odo.y_m == pytest.approx(-1.0 + 0.11, abs=1e-15)  # 1 rad * R forward along +y
    assert odo.theta_rad == pytest.approx(math.pi / 2)


def test_reseed_makes_the_next_reading_a_new_origin() -> None:
    odo = Odometry(GEO)
    odo.update(0.0, 0.0)
    odo.reseed()
    odo.update(1e6, -1e6)  # e.g. a drive restarted and reports a new origin
    assert odo.pose == (0.0, 0.0, 0.0)


def test_non_finite_angle_raises_naming_the_wheel_and_keeps_the_state() -> None:
    odo = Odometry(GEO)
    odo.update(0.0, 0.0)
    odo.update(1.0, 1.0)
    before = odo.pose
    with pytest.raises(ValueError, match="left_angle_rad"):
        odo.update(2.0, math.nan)
    with pytest.raises(ValueError, match="right_angle_rad"):
        odo.update(math.inf, 2.0)
    assert odo.pose == before


def test_one_turn_on_a_circle_returns_to_the_start_within_1_mm_with_exact_encoders() -> None:
    radius_m, speed_m_s, dt_s = 2.0, 0.1, 0.01
    steps = 12566  # one turn = 2 pi D / v = 125.66 s; pick omega so it is exactly 12566 periods
    omega = 2 * math.pi / (steps * dt_s)
    right, left = GEO.inverse(omega * radius_m, omega)
    assert omega * radius_m == pytest.approx(speed_m_s, rel=1e-4)
    plant = Plant(WheelParams(), WheelParams(), LA)
    odo = Odometry(GEO)
    plant.set_wheel_command(right, left)
    for _ in range(steps):
        odo.update(plant.right.encoder_angle_rad(), plant.left.encoder_angle_rad())
        plant.step(dt_s)
    plant.set_wheel_command(0.0, 0.0)
    for _ in range(2):  # read the final angles, then once more at rest: the trapezoid settles
        odo.update(plant.right.encoder_angle_rad(), plant.left.encoder_angle_rad())
        plant.step(dt_s)
    assert math.hypot(odo.x_m, odo.y_m) < 1e-3
    assert odo.theta_rad == pytest.approx(2 * math.pi, abs=1e-9)
    assert math.hypot(odo.x_m - plant.x_m, odo.y_m - plant.y_m) < 1e-6  # and agrees with the truth


def test_unwrapped_counter_follows_a_32_bit_counter_across_the_wrap() -> None:
    counts_per_rev = 4096
    counter = UnwrappedCounter(2 * math.pi / counts_per_rev, period_native=2**32)
    raw = [2**32 - 2048, 2**32 - 1, 0, 2047, 4095]  # counts, wrapping once
    values = [counter.update(r) for r in raw]
    # Steps: +2047, +1, +2047, +2048 counts -> total 6143 counts after the first reading.
    assert values[-1] - values[0] == pytest.approx(6143 * 2 * math.pi / counts_per_rev, rel=1e-12)
    assert values[0] == pytest.approx(-2048 * 2 * math.pi / counts_per_rev)  # seeded as signed int32
    assert all(b > a for a, b in itertools.pairwise(values))


def test_unwrapped_counter_differences_float32_turns_before_scaling() -> None:
    counter = UnwrappedCounter(2 * math.pi)  # turns -> rad, no wrap
    far = np.float32(1.0e5)  # float32 resolution here is 0.0078125 turn
    counter.update(float(far))
    stepped = float(np.nextafter(far, np.float32(np.inf)))
    value = counter.update(stepped)
    # One float32 step (0.0078125 turn) is kept exactly: 2 pi * 1e5 + 2 pi * 0.0078125.
    assert value - 2 * math.pi * 1.0e5 == pytest.approx(2 * math.pi * 0.0078125, abs=1e-9)
    with pytest.raises(ValueError, match="raw"):
        counter.update(math.nan)
