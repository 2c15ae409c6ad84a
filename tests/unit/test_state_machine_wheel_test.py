"""The wheel test command (commissioning): per-wheel speeds through the limiter, under every
safety check, ended by a stop, the cmd_vel timeout, a fault or an e-stop like any teleop setpoint."""

from __future__ import annotations

import math

import pytest

from drivers.base import WheelFeedback
from wmr_drive.core.state_machine import EStop, State, Stop
from wmr_drive.core.state_machine_types import WHEEL_TEST_MAX_RIM_SPEED_M_S, Accepted, WheelTest

from .test_state_machine import STOP_CALLS, Rig, rejected, reply


def test_one_wheel_turns_and_the_other_holds_zero_through_the_limiter() -> None:
    rig = Rig(wheel_accel_limit_rad_s2=10.0)
    rig.arm()
    out = rig.step(WheelTest(1.0, 0.0, rig.t_s))
    assert reply(out, rig.tickets[0]) == Accepted({"ok": True})
    assert rig.state() == State.TELEOP
    assert out.wheel_speeds_rad_s is not None
    right, left = out.wheel_speeds_rad_s
    assert 0.0 < right <= 10.0 * 0.01 + 1e-9 and left == 0.0  # ramped at the acceleration limit
    for _ in range(30):
        out = rig.step(WheelTest(1.0, 0.0, rig.t_s))
    assert out.wheel_speeds_rad_s == pytest.approx((1.0, 0.0))


@pytest.mark.parametrize(("right", "left", "why"), [
    (2.0, 0.0, "rim would move"),  # 2 rad/s at r = 0.1 m: 0.2 m/s
    (0.0, -25.0, "exceeds the wheel speed limit"),
    (math.nan, 0.0, "finite"),
])
def test_a_wheel_test_beyond_the_limits_is_rejected(right: float, left: float, why: str) -> None:
    rig = Rig()
    rig.arm()
    out = rig.step(WheelTest(right, left, rig.t_s))
    assert why in rejected(out, rig.tickets[0])
    assert rig.state() == State.IDLE and out.wheel_speeds_rad_s == (0.0, 0.0)


def test_the_rim_speed_cap_is_the_commissioning_limit() -> None:
    assert WHEEL_TEST_MAX_RIM_SPEED_M_S == 0.15
    rig = Rig()
    rig.arm()
    out = rig.step(WheelTest(1.5, -1.5, rig.t_s))  # exactly 0.15 m/s at r = 0.1 m
    assert reply(out, rig.tickets[0]) == Accepted({"ok": True})


def test_a_wheel_test_needs_armed_drives() -> None:
    rig = Rig()
    rig.arm()
    rig.fault()
    out = rig.step(WheelTest(0.5, 0.0, rig.t_s))
    assert "send reset first" in rejected(out, rig.tickets[0])


def test_a_stop_ramps_both_wheels_to_zero_without_the_controller() -> None:
    rig = Rig(wheel_accel_limit_rad_s2=10.0)
    rig.arm()
    for _ in range(30):
        rig.step(WheelTest(1.0, 0.0, rig.t_s))
    out = rig.step(Stop())
    assert rig.state() == State.IDLE and rig.machine.cmd_vel is None
    assert out.wheel_speeds_rad_s is not None and 0.0 < out.wheel_speeds_rad_s[0] < 1.0  # ramping down
    for _ in range(20):
        out = rig.step()
    assert out.wheel_speeds_rad_s == (0.0, 0.0)


def test_a_silent_tool_ends_the_wheel_test_at_the_cmd_vel_timeout() -> None:
    rig = Rig(cmd_vel_timeout_s=0.1)
    rig.arm()
    rig.step(WheelTest(1.0, 0.0, rig.t_s))
    for _ in range(12):
        rig.step()
    assert rig.state() == State.IDLE and rig.machine.cmd_vel is None


def test_a_fault_or_an_estop_during_a_wheel_test_zeroes_and_disables_at_once() -> None:
    for ending in ("fault", "estop"):
        rig = Rig()
        rig.arm()
        for _ in range(10):
            rig.step(WheelTest(1.0, 0.0, rig.t_s))
        if ending == "fault":
            out = rig.step(fb_r=WheelFeedback(0.0, 0.0, rig.t_s - 1.0))
            assert rig.state() == State.FAULT
        else:
            out = rig.step(EStop())
            assert rig.state() == State.ESTOP
        assert out.calls == STOP_CALLS and out.wheel_speeds_rad_s == (0.0, 0.0)
        assert rig.machine.cmd_vel is None
