"""The plant's dead time (WheelParams.motor_delay_s): a pure transport delay on each wheel's command."""

from __future__ import annotations

import math

import pytest

from sim_bus.plant import Plant, WheelParams


def _run(right: WheelParams, left: WheelParams, steps: list[tuple[float, float, float]]) -> list[tuple[float, ...]]:
    """steps: (dt_s, right command, left command) given at the start of each step; -> (t, w_r, w_l, x, th) after."""
    plant = Plant(right, left, 0.32)
    out: list[tuple[float, ...]] = []
    for dt_s, r, lft in steps:
        plant.set_wheel_command(r, lft)
        plant.step(dt_s)
        out.append((plant.t_s, plant.right.speed_rad_s, plant.left.speed_rad_s, plant.x_m, plant.theta_rad))
    return out


def test_a_step_shows_up_exactly_the_dead_time_later() -> None:
    delay_s = 0.03
    plant = Plant(WheelParams(motor_delay_s=delay_s), WheelParams(), 0.32)
    plant.step(0.1)
    plant.set_wheel_command(2.0, 2.0)  # given at t = 0.1
    angles = []
    for _ in range(10):
        plant.step(0.01)
        angles.append(plant.right.angle_rad)
    # the undelayed left wheel turns from t = 0.1; the right one from t = 0.13 exactly
    assert plant.left.angle_rad == pytest.approx(2.0 * 0.1)
    assert angles[:3] == [0.0, 0.0, 0.0]
    assert angles[3] == pytest.approx(2.0 * 0.01)
    assert plant.right.angle_rad == pytest.approx(2.0 * (0.1 - delay_s))
    assert plant.right.speed_rad_s == 2.0


def test_a_change_inside_a_step_splits_it_at_the_due_instant() -> None:
    plant = Plant(WheelParams(motor_delay_s=0.025, motor_time_constant_s=0.05), WheelParams(), 0.32)
    plant.set_wheel_command(1.0, 0.0)
    plant.step(0.1)  # due at 0.025: 0.075 s of lag response
    expected_speed = 1.0 - math.exp(-0.075 / 0.05)
    assert plant.right.speed_rad_s == pytest.approx(expected_speed, rel=1e-12)
    # angle = integral of the lag from 0.025 to 0.1
    expected_angle = 0.075 - 0.05 * (1.0 - math.exp(-0.075 / 0.05))
    assert plant.right.angle_rad == pytest.approx(expected_angle, rel=1e-12)


def test_the_delayed_wheel_replays_the_undelayed_one_shifted_by_its_dead_time() -> None:
    commands = [(0.01, 3.0 * math.sin(0.1 * k), 1.0) for k in range(200)]
    plain = _run(WheelParams(motor_time_constant_s=0.04), WheelParams(), commands)
    late = _run(WheelParams(motor_time_constant_s=0.04, motor_delay_s=0.05), WheelParams(), commands)
    for k in range(195):
        assert late[k + 5][1] == pytest.approx(plain[k][1], abs=1e-12)
    assert all(row[1] == 0.0 for row in late[:5])


def test_a_negative_dead_time_is_refused() -> None:
    with pytest.raises(ValueError, match="motor_delay_s"):
        Plant(WheelParams(motor_delay_s=-0.01), WheelParams(), 0.32)
