"""The emulated ODrive axis alone: bytes in, state and bytes out, no bus."""

from __future__ import annotations

import math
import random
import struct
from typing import Any

import pytest

from sim_bus import mounting
from sim_bus.odrive import ODRIVE_0_6_ERRORS, AxisMount, AxisSettings, OdriveAxisSim
from tests.sim.conftest import (
    CLEAR_ERRORS,
    CLOSED_LOOP,
    ESTOP,
    IDLE,
    SET_AXIS_STATE,
    SET_CONTROLLER_MODE,
    SET_INPUT_VEL,
    SET_LIMITS,
)

NODE = 3


def make_axis(**settings: Any) -> OdriveAxisSim:
    return OdriveAxisSim("right", AxisMount(node_id=NODE, gear_ratio=2.0, direction=-1), AxisSettings(**settings))


def send(axis: OdriveAxisSim, cmd: int, data: bytes, t_s: float = 0.0) -> bool:
    return axis.handle_frame(NODE << 5 | cmd, data, t_s)


def arm(axis: OdriveAxisSim, t_s: float = 0.0) -> None:
    send(axis, SET_AXIS_STATE, struct.pack("<I", CLOSED_LOOP), t_s)


def test_heartbeat_of_a_fresh_axis_is_idle_without_error_in_eight_bytes() -> None:
    axis = make_axis()
    # u32 error 0, u8 state 1 (IDLE), motor/encoder flags 0, byte 7 = trajectory-done bit 7 set.
    assert axis.heartbeat_payload() == bytes([0, 0, 0, 0, 1, 0, 0, 0x80])
    assert axis.heartbeat_id == NODE << 5 | 0x01  # 0x61
    assert axis.encoder_id == NODE << 5 | 0x09  # 0x69


def test_frames_for_another_node_are_not_taken() -> None:
    axis = make_axis()
    assert not axis.handle_frame((NODE + 1) << 5 | SET_AXIS_STATE, struct.pack("<I", CLOSED_LOOP), 0.0)
    assert not axis.handle_frame(NODE << 5 | SET_AXIS_STATE, struct.pack("<I", CLOSED_LOOP), 0.0, is_extended_id=True)
    assert axis.state_name == "IDLE"


def test_set_axis_state_closed_loop_arms_and_idle_disarms_with_four_or_eight_bytes() -> None:
    axis = make_axis()
    send(axis, SET_AXIS_STATE, struct.pack("<I", CLOSED_LOOP))
    assert axis.armed and axis.heartbeat_payload()[4] == 8
    send(axis, SET_AXIS_STATE, struct.pack("<II", IDLE, 0))  # the DBC's 8-byte form
    assert not axis.armed and axis.heartbeat_payload()[4] == 1


def test_velocity_command_is_ignored_unless_closed_loop() -> None:
    axis = make_axis()
    send(axis, SET_INPUT_VEL, struct.pack("<ff", 5.0, 0.0))
    assert axis.wheel_command_rad_s == 0.0
    assert axis.counters["vel_ignored"] == 1
    arm(axis)
    send(axis, SET_INPUT_VEL, struct.pack("<ff", 5.0, 0.0))
    # wheel rad/s = motor rev/s * 2π * direction / gear = 5 * 2π * (-1) / 2 = -5π
    assert axis.wheel_command_rad_s == pytest.approx(-5.0 * math.pi)


def test_encoder_estimates_apply_direction_and_gear() -> None:
    axis = make_axis()
    # plant motor position 1.5 rev (gear applied) → wire pos = direction * 1.5 = -1.5 rev;
    # wheel 2π rad/s = 1 wheel rev/s → motor 2 rev/s → wire vel = -2 rev/s.
    pos, vel = axis.encoder_estimates(1.5, 2.0 * math.pi)
    assert (pos, vel) == (pytest.approx(-1.5), pytest.approx(-2.0))
    assert struct.unpack("<ff", axis.encoder_payload(pos, vel)) == (-1.5, -2.0)


def test_the_per_step_shortcuts_round_exactly_as_the_mounting_conversions() -> None:
    # wheel_command_rad_s and encoder_frame_payload spell mounting's conversions out for speed;
    # they must give the very same bits, for every gear, direction and value.
    rng = random.Random(19)
    for gear, direction in ((1.0, 1), (2.0, -1), (7.3, 1), (0.37, -1)):
        axis = OdriveAxisSim("right", AxisMount(node_id=NODE, gear_ratio=gear, direction=direction))
        axis.reboot(rng.uniform(-50.0, 50.0))  # a non-zero position origin
        arm(axis)
        assert axis.armed
        for _ in range(200):
            setpoint, pos, speed = rng.uniform(-40.0, 40.0), rng.uniform(-1e4, 1e4), rng.uniform(-60.0, 60.0)
            axis.vel_setpoint_rev_s = setpoint
            assert axis.wheel_command_rad_s == mounting.wheel_speed_rad_s(axis.mount, setpoint)
            assert axis.encoder_frame_payload(pos, speed) == axis.encoder_payload(*axis.encoder_estimates(pos, speed))


def test_closed_loop_is_refused_while_an_error_is_active() -> None:
    axis = make_axis()
    send(axis, ESTOP, b"")
    arm(axis)
    assert not axis.armed
    assert axis.counters["closed_loop_refused"] == 1
    send(axis, CLEAR_ERRORS, b"")
    arm(axis)
    assert axis.armed


def test_estop_sets_the_0_5_error_bit_and_goes_idle() -> None:
    axis = make_axis()
    arm(axis)
    send(axis, SET_INPUT_VEL, struct.pack("<ff", 1.0, 0.0))
    send(axis, ESTOP, b"")
    err, state = struct.unpack_from("<IB", axis.heartbeat_payload())
    assert (err, state) == (0x4000, IDLE)  # ESTOP_REQUESTED in the 0.5.6 DBC's Axis_Error table
    assert axis.wheel_command_rad_s == 0.0


def test_clear_errors_keeps_the_state_and_zeroes_the_error() -> None:
    axis = make_axis()
    send(axis, ESTOP, b"")
    send(axis, CLEAR_ERRORS, b"")
    assert struct.unpack_from("<IB", axis.heartbeat_payload()) == (0, IDLE)


def test_non_velocity_control_mode_refuses_closed_loop_and_velocity_mode_restores_it() -> None:
    axis = make_axis()
    send(axis, SET_CONTROLLER_MODE, struct.pack("<II", 3, 1))  # POSITION_CONTROL
    arm(axis)
    assert not axis.armed
    send(axis, SET_CONTROLLER_MODE, struct.pack("<II", 2, 1))  # VELOCITY, PASSTHROUGH
    arm(axis)
    assert axis.armed
    assert (axis.control_mode, axis.input_mode) == (2, 1)


def test_vel_ramp_moves_the_setpoint_at_the_ramp_rate() -> None:
    axis = make_axis(vel_ramp_rate_rev_s2=4.0, watchdog_timeout_s=0.0)
    send(axis, SET_CONTROLLER_MODE, struct.pack("<II", 2, 2))  # VELOCITY, VEL_RAMP
    arm(axis)
    send(axis, SET_INPUT_VEL, struct.pack("<ff", 10.0, 0.0))
    axis.update(0.5)
    # 4 rev/s² for 0.5 s → 2 rev/s, still below the 10 rev/s input.
    assert axis.vel_setpoint_rev_s == pytest.approx(2.0)
    axis.update(5.0)
    assert axis.vel_setpoint_rev_s == pytest.approx(10.0)  # reached, no overshoot


def test_set_limits_clamps_velocity_commands() -> None:
    axis = make_axis()
    arm(axis)
    send(axis, SET_LIMITS, struct.pack("<ff", 3.0, 20.0))
    send(axis, SET_INPUT_VEL, struct.pack("<ff", -7.0, 0.0))
    assert axis.vel_setpoint_rev_s == -3.0  # clamped to -vel_limit
    assert axis.current_limit_a == 20.0


@pytest.mark.parametrize(
    ("cmd", "data", "counter"),
    [
        (SET_INPUT_VEL, struct.pack("<f", 1.0), "bad_length"),
        (SET_INPUT_VEL, struct.pack("<ff", math.nan, 0.0), "non_finite"),
        (SET_INPUT_VEL, struct.pack("<ff", 1.0, math.inf), "non_finite"),
        (SET_LIMITS, struct.pack("<ff", math.nan, 1.0), "non_finite"),
        (SET_LIMITS, struct.pack("<fff", 1.0, 1.0, 1.0)[:7], "bad_length"),
        (SET_CONTROLLER_MODE, struct.pack("<I", 2), "bad_length"),
        (SET_AXIS_STATE, b"\x08\x00", "bad_length"),
    ],
)
def test_malformed_frames_are_ignored_counted_and_do_not_feed_the_watchdog(cmd: int, data: bytes, counter: str) -> None:
    axis = make_axis(watchdog_timeout_s=0.1)
    arm(axis, 0.0)
    send(axis, SET_INPUT_VEL, struct.pack("<ff", 1.0, 0.0), 0.0)
    send(axis, cmd, data, 0.05)
    assert axis.counters[counter] == 1
    assert axis.vel_setpoint_rev_s == 1.0  # unchanged
    axis.update(0.1)  # 0.1 s after the last good frame at t = 0
    assert not axis.armed


def test_watchdog_disarms_after_the_timeout_without_frames() -> None:
    axis = make_axis(watchdog_timeout_s=0.2)
    arm(axis, 1.0)
    send(axis, SET_INPUT_VEL, struct.pack("<ff", 1.0, 0.0), 1.1)
    assert axis.next_event_s() == pytest.approx(1.3)  # last frame 1.1 + 0.2
    axis.update(1.29)
    assert axis.armed
    axis.update(1.3)
    err, state = struct.unpack_from("<IB", axis.heartbeat_payload())
    assert (err, state) == (0x800, IDLE)  # WATCHDOG_TIMER_EXPIRED (0.5.6 DBC)
    assert axis.wheel_command_rad_s == 0.0


def test_watchdog_zero_disables_it() -> None:
    axis = make_axis(watchdog_timeout_s=0.0)
    arm(axis, 0.0)
    axis.update(1000.0)
    assert axis.armed and axis.next_event_s() == math.inf


def test_injected_error_latches_until_cleared_after_the_fault_is_gone() -> None:
    axis = make_axis()
    arm(axis)
    axis.set_fault(True)
    hb = axis.heartbeat_payload()
    assert struct.unpack_from("<IB", hb) == (0x40, IDLE) and hb[5] == 1  # MOTOR_FAILED, motor flag
    send(axis, CLEAR_ERRORS, b"")
    assert axis.axis_error == 0x40  # re-asserted while the fault is on
    axis.set_fault(False)
    assert axis.axis_error == 0x40  # latched
    send(axis, CLEAR_ERRORS, b"")
    arm(axis)
    assert axis.armed and axis.heartbeat_payload()[5] == 0


def test_firmware_0_6_error_bits_are_available() -> None:
    axis = OdriveAxisSim("left", AxisMount(node_id=1), AxisSettings(error_bits=ODRIVE_0_6_ERRORS))
    axis.handle_frame(1 << 5 | ESTOP, b"", 0.0)
    assert axis.axis_error == 0x0200_0000


def test_heartbeat_and_estimates_decode_with_the_odrive_dbc(dbc: Any) -> None:
    axis = OdriveAxisSim("right", AxisMount(node_id=1))
    axis.handle_frame(1 << 5 | SET_AXIS_STATE, struct.pack("<I", CLOSED_LOOP), 0.0)
    axis.set_fault(True)
    hb = dbc.decode_message(axis.heartbeat_id, axis.heartbeat_payload(), decode_choices=False)
    assert hb == {
        "Axis_Error": 0x40,
        "Axis_State": 1,
        "Motor_Error_Flag": 1,
        "Encoder_Error_Flag": 0,
        "Controller_Error_Flag": 0,
        "Trajectory_Done_Flag": 1,
    }
    assert dbc.get_message_by_frame_id(axis.heartbeat_id).length == len(axis.heartbeat_payload())
    est = dbc.decode_message(axis.encoder_id, axis.encoder_payload(12.5, -0.25))
    assert est == {"Pos_Estimate": 12.5, "Vel_Estimate": -0.25}  # both exact in float32
