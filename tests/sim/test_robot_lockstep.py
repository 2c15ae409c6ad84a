"""SimRobot in lock-step on a python-can virtual bus, driven with raw CANSimple frames."""

from __future__ import annotations

import math
import struct
import time
from dataclasses import replace
from typing import Any

import can
import pytest

from sim_bus.faults import FaultParams
from sim_bus.odrive import AxisMount
from sim_bus.plant import WheelParams
from sim_bus.robot import SimParams, SimRobot
from tests.sim.conftest import (
    ENCODER,
    HEARTBEAT,
    IDLE,
    SET_CONTROLLER_MODE,
    SET_LIMITS,
    closed_loop,
    estimates_of,
    frame,
    heartbeat_of,
    input_vel,
)

NO_WATCHDOG = SimParams(watchdog_timeout_s=0.0)


def f32(x: float) -> float:
    return float(struct.unpack("<f", struct.pack("<f", x))[0])


def test_cyclic_frames_follow_their_periods_from_time_zero(make_rig: Any) -> None:
    rig = make_rig()
    for k in range(101):
        rig.step_to(k * 0.01)
    h = rig.host
    # Estimates every 10 ms at t = 0, 0.01, ..., 1.0 → 101 per axis; heartbeats every 100 ms → 11.
    assert len(h.of(0, ENCODER)) == 101 and len(h.of(1, ENCODER)) == 101
    assert len(h.of(0, HEARTBEAT)) == 11 and len(h.of(1, HEARTBEAT)) == 11
    assert {m.arbitration_id for m in h.received} == {0x001, 0x009, 0x021, 0x029}
    assert all(len(m.data) == 8 and not m.is_extended_id for m in h.received)


def test_feedback_read_right_after_advance_is_sampled_at_that_instant(make_rig: Any) -> None:
    rig = make_rig(NO_WATCHDOG)
    rig.step_to(0.0)
    rig.host.send(closed_loop(0), input_vel(0, 2.0))  # applied at t = 0
    for k in range(1, 51):
        got = rig.step_to(k * 0.01)
        (enc,) = rig.host.of(0, ENCODER, got)
        pos, vel = estimates_of(enc)
        # 2 rev/s from t = 0, no lag: pos = 2 * t exactly at the sampling instant t = k * 10 ms.
        assert pos == pytest.approx(f32(2.0 * k * 0.01), abs=1e-6)
        assert vel == 2.0


def test_one_long_advance_sends_every_due_frame_with_its_own_instants_state(make_rig: Any) -> None:
    rig = make_rig(NO_WATCHDOG)
    rig.step_to(0.0)
    rig.host.send(closed_loop(0), input_vel(0, 2.0))
    got = rig.step_to(0.035)
    positions = [estimates_of(m)[0] for m in rig.host.of(0, ENCODER, got)]
    # Due at 0.01, 0.02, 0.03 (0.04 is later than 0.035): pos = 2 rev/s * t.
    assert positions == pytest.approx([0.02, 0.04, 0.06], abs=1e-6)


def test_motor_lag_is_sampled_exactly_at_the_frame_instant(make_rig: Any) -> None:
    params = replace(NO_WATCHDOG, right_wheel=WheelParams(radius_m=0.1, motor_time_constant_s=0.1))
    rig = make_rig(params)
    rig.step_to(0.0)
    rig.host.send(closed_loop(0), input_vel(0, 1.0))
    got = rig.step_to(0.1)
    _, vel = estimates_of(rig.host.of(0, ENCODER, got)[-1])
    # First-order lag from rest: v(t) = 1 rev/s * (1 - e^(-t/τ)), at t = τ: 1 - e^-1 ≈ 0.632.
    assert vel == pytest.approx(1.0 - math.exp(-1.0), rel=1e-6)


def test_gear_and_direction_convert_between_motor_and_wheel_units(make_rig: Any) -> None:
    params = replace(
        NO_WATCHDOG,
        left_wheel=WheelParams(radius_m=0.1, gear_ratio=5.0),
        left_axis=AxisMount(node_id=1, gear_ratio=5.0, direction=-1),
    )
    rig = make_rig(params)
    rig.step_to(0.0)
    rig.host.send(closed_loop(1), input_vel(1, -10.0))
    got = rig.step_to(1.0)
    # wheel rad/s = motor rev/s * 2π * direction / gear = -10 * 2π * (-1) / 5 = 4π; for 1 s → 4π rad.
    assert rig.robot.plant.left.angle_rad == pytest.approx(4.0 * math.pi)
    pos, vel = estimates_of(rig.host.of(1, ENCODER, got)[-1])
    # motor rev = direction * gear * wheel rev = -1 * 5 * 2 = -10 rev; vel the command, -10 rev/s.
    assert (pos, vel) == (pytest.approx(-10.0, abs=1e-5), pytest.approx(-10.0))


def test_driving_both_wheels_forward_moves_the_truth_pose_straight_ahead(make_rig: Any) -> None:
    params = replace(NO_WATCHDOG, right_wheel=WheelParams(radius_m=0.1), left_wheel=WheelParams(radius_m=0.1))
    rig = make_rig(params)
    rig.step_to(0.0)
    # Right direction +1, left -1: +1 and -1 motor rev/s are both 1 wheel rev/s forward.
    rig.host.send(closed_loop(0), closed_loop(1), input_vel(0, 1.0), input_vel(1, -1.0))
    rig.step_to(2.0)
    x, y, theta = rig.robot.truth_pose
    # 2π rad/s * 0.1 m = 0.2π m/s for 2 s → x = 0.4π ≈ 1.2566 m, no turn.
    assert x == pytest.approx(0.4 * math.pi) and y == pytest.approx(0.0) and theta == pytest.approx(0.0)


def test_vel_ramp_mode_and_limits_set_over_the_bus_shape_the_wheel_speed(make_rig: Any) -> None:
    rig = make_rig(replace(NO_WATCHDOG, vel_ramp_rate_rev_s2=2.0))
    rig.step_to(0.0)
    rig.host.send(
        frame(0, SET_CONTROLLER_MODE, struct.pack("<II", 2, 2)),  # VELOCITY_CONTROL, VEL_RAMP
        frame(0, SET_LIMITS, struct.pack("<ff", 1.5, 10.0)),  # vel_limit 1.5 rev/s
        closed_loop(0),
        input_vel(0, 5.0),
    )
    for k in range(1, 51):
        got = rig.step_to(k * 0.01)
    # Ramp 2 rev/s² from 0; the wheel holds each 10 ms step's starting setpoint (zero-order
    # hold), so at t = 0.5 it runs at the setpoint of 0.49 s: 2 * 0.49 = 0.98 rev/s.
    assert estimates_of(rig.host.of(0, ENCODER, got)[-1])[1] == pytest.approx(0.98, abs=1e-6)
    for k in range(51, 101):
        got = rig.step_to(k * 0.01)
    # The ramp reached the 1.5 rev/s limit at 0.75 s (not the 5 rev/s input).
    assert estimates_of(rig.host.of(0, ENCODER, got)[-1])[1] == pytest.approx(1.5)


def test_velocity_is_ignored_until_the_axis_is_in_closed_loop(make_rig: Any) -> None:
    rig = make_rig(NO_WATCHDOG)
    rig.step_to(0.0)
    rig.host.send(input_vel(0, 3.0))
    got = rig.step_to(0.5)
    assert estimates_of(rig.host.of(0, ENCODER, got)[-1]) == (0.0, 0.0)
    assert rig.robot.counters()["right.vel_ignored"] == 1


def test_encoder_position_is_quantised_to_counts_per_motor_rev_and_sent_as_float32(make_rig: Any) -> None:
    params = replace(NO_WATCHDOG, right_wheel=WheelParams(encoder_counts_per_rev=100))
    rig = make_rig(params)
    rig.step_to(0.0)
    rig.host.send(closed_loop(0), input_vel(0, 0.123))
    got = rig.step_to(1.0)
    pos, _ = estimates_of(rig.host.of(0, ENCODER, got)[-1])
    # 0.123 rev/s * 1 s = 12.3 counts → floor 12 → 0.12 rev, carried as float32.
    assert pos == f32(0.12)


def test_watchdog_over_the_bus_disarms_and_reports_the_error(make_rig: Any) -> None:
    rig = make_rig(SimParams(watchdog_timeout_s=0.2))
    rig.step_to(0.0)
    rig.host.send(closed_loop(0), input_vel(0, 1.0))  # the last frame, at t = 0
    rig.step_to(0.19)
    assert rig.robot.axes["right"].armed
    got = rig.step_to(0.3)
    # Trips at exactly 0.2 s; the heartbeat at 0.3 says WATCHDOG_TIMER_EXPIRED (0x800), IDLE.
    assert heartbeat_of(rig.host.of(0, HEARTBEAT, got)[-1]) == (0x800, IDLE)
    # Wheel follows at once (no lag): position frozen at 1 rev/s * 0.2 s, speed 0.
    assert estimates_of(rig.host.of(0, ENCODER, got)[-1]) == (pytest.approx(0.2, abs=1e-6), 0.0)
    assert rig.robot.counters()["right.watchdog_trips"] == 1


def test_frames_fed_every_cycle_keep_the_watchdog_quiet(make_rig: Any) -> None:
    rig = make_rig(SimParams(watchdog_timeout_s=0.05))
    rig.step_to(0.0)
    rig.host.send(closed_loop(0))
    for k in range(1, 201):
        rig.host.send(input_vel(0, 0.5))
        rig.step_to(k * 0.01)
    assert rig.robot.axes["right"].armed and rig.robot.counters()["right.watchdog_trips"] == 0


def _scripted_run(seed: int) -> list[tuple[int, bytes]]:
    bus_name = f"det-{seed}-{time.monotonic_ns()}"
    sim = can.Bus(interface="virtual", channel=bus_name)
    host = can.Bus(interface="virtual", channel=bus_name)
    try:
        params = replace(NO_WATCHDOG, faults=FaultParams(drop_fraction=0.3, seed=seed))
        robot = SimRobot(params, sim)
        out: list[tuple[int, bytes]] = []
        host.send(closed_loop(0))
        host.send(closed_loop(1))
        for k in range(1, 101):
            host.send(input_vel(0, 0.01 * k))
            host.send(input_vel(1, -0.02 * k))
            robot.advance_to(k * 0.01)
            while (m := host.recv(0)) is not None:
                out.append((m.arbitration_id, bytes(m.data)))
        return out
    finally:
        host.shutdown()
        sim.shutdown()


def test_same_inputs_and_seed_give_the_same_frames() -> None:
    first, second = _scripted_run(7), _scripted_run(7)
    assert first == second
    assert _scripted_run(8) != first  # the seed matters: the lost frames differ


def test_gear_of_plant_and_axis_must_agree() -> None:
    params = SimParams(right_wheel=WheelParams(gear_ratio=10.0))  # axis gear stays 1.0
    bus = can.Bus(interface="virtual", channel="gear-mismatch")
    try:
        with pytest.raises(ValueError, match="gear_ratio"):
            SimRobot(params, bus)
    finally:
        bus.shutdown()


def test_every_frame_the_axes_send_decodes_with_the_odrive_dbc(make_rig: Any, dbc: Any) -> None:
    rig = make_rig(SimParams(watchdog_timeout_s=0.1))
    rig.step_to(0.0)
    rig.host.send(closed_loop(0), input_vel(0, 1.5), closed_loop(1), input_vel(1, -0.5))
    rig.host.send(frame(1, 0x02))  # estop the left axis
    got = rig.step_to(0.5)  # the right axis's watchdog trips at 0.1
    assert got
    for m in got:
        dbc.decode_message(m.arbitration_id, m.data)  # raises on a length or layout mismatch
    heartbeats = [m for m in got if m.arbitration_id & 0x1F == 1]
    last_hb = {m.arbitration_id: dbc.decode_message(m.arbitration_id, m.data) for m in heartbeats}
    # The DBC's own names for the bits the emulation set.
    assert str(last_hb[0x001]["Axis_Error"]) == "WATCHDOG_TIMER_EXPIRED"
    assert str(last_hb[0x021]["Axis_Error"]) == "ESTOP_REQUESTED"
    assert str(last_hb[0x001]["Axis_State"]) == "IDLE"


def test_lockstep_runs_sixty_seconds_of_two_axes_at_100_hz_much_faster_than_real_time(make_rig: Any) -> None:
    rig = make_rig()
    h = rig.host
    rig.step_to(0.0)
    h.send(closed_loop(0), closed_loop(1))
    start = time.perf_counter()
    for k in range(1, 6001):
        h.drain()
        h.send(input_vel(0, 1.0), input_vel(1, -1.0))
        rig.robot.advance_to(k * 0.01)
    elapsed_s = time.perf_counter() - start
    factor = 60.0 / elapsed_s
    print(f"lock-step: 60 s simulated in {elapsed_s:.3f} s wall → {factor:.0f}x real time")
    assert factor >= 10.0  # a generous sanity bound only; machines are shared
    # 1 wheel rev/s, radius 0.11 m, for 60 s: x = 2π * 0.11 * 60 ≈ 41.47 m.
    assert rig.robot.truth_pose[0] == pytest.approx(2.0 * math.pi * 0.11 * 60.0)
