"""The pure state machine, continued: FAULT/ESTOP and the reset rules, command rejections, no stale
command after a fault, and STOPPING. The rig and helpers are those of test_state_machine.py.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import pytest

from drivers.base import WheelFeedback
from tests.unit.test_state_machine import STOP_CALLS, Rig, line, rejected, replies, reply, status
from wmr_drive.core.state_machine import (
    Accepted,
    CmdVel,
    DriveAction,
    DriveCall,
    EStop,
    Pending,
    PrebuiltTrajectory,
    Rejected,
    Reset,
    SetPose,
    StartTrajectory,
    State,
    Stop,
)
from wmr_drive.core.trajectories import Trajectory, TrajectoryError, hold_at


# ---------------------------------------------------------------------------- FAULT / ESTOP and reset
def test_an_estop_from_every_armed_state_holds_estop() -> None:
    for first in (None, line(), CmdVel(0.1, 0.0, 0.0)):
        rig = Rig(cmd_vel_timeout_s=0.0)
        rig.arm()
        if first is not None:
            rig.step(first)
        out = rig.step(EStop())
        assert reply(out, rig.tickets[0]) == Accepted({"ok": True, "state": "ESTOP"})
        assert out.calls == STOP_CALLS and out.wheel_speeds_rad_s == (0.0, 0.0)
        assert rig.state() == State.ESTOP and rig.machine.fault == "e-stop requested"


@pytest.mark.parametrize(
    ("kwargs", "cause"),
    [
        ({"st_r": lambda t: status(alive_s=t - 0.5)}, "right drive: heartbeat missing"),
        ({"st_l": lambda t: status(alive_s=None)}, "left drive: heartbeat missing"),
        ({"fb_l": lambda t: WheelFeedback(0.0, 0.0, t - 0.2)}, "left wheel: feedback lost"),
        ({"fb_r": lambda t: None}, "right wheel: feedback lost"),
        ({"fb_r": lambda t: WheelFeedback(math.nan, 0.0, t)}, "right wheel: non-finite feedback"),
    ],
)
def test_reset_is_refused_while_the_cause_is_present(kwargs: dict[str, Any], cause: str) -> None:
    rig = Rig()
    rig.arm()
    rig.fault()
    t_next = round(rig.t_s + 0.01, 9)
    out = rig.step(Reset(), **{k: v(t_next) for k, v in kwargs.items()})
    assert rejected(out, rig.tickets[0]) == f"cannot reset: {cause}"
    assert out.calls == [] and rig.state() == State.FAULT and rig.machine.arming_since_s is None


def test_a_drive_error_is_cleared_by_re_arming_so_it_does_not_block_reset() -> None:
    rig = Rig()
    rig.arm()
    error = status(armed=False, state="IDLE", code=0x40, text="MOTOR_FAILED")
    rig.step(st_r=dataclasses.replace(error, alive_stamp_s=rig.t_s + 0.01))
    assert rig.state() == State.FAULT
    out = rig.step(Reset(), st_r=dataclasses.replace(error, alive_stamp_s=rig.t_s + 0.01))
    assert reply(out, rig.tickets[0]) == Pending()
    assert out.calls == [DriveCall(DriveAction.REQUEST_ENABLE, rig.tickets[0])]


def test_reset_re_arms_and_is_answered_when_arming_completes() -> None:
    rig = Rig()
    rig.arm()
    rig.fault()
    out = rig.step(Reset())
    ticket = rig.tickets[0]
    assert reply(out, ticket) == Pending()
    assert out.calls == [DriveCall(DriveAction.REQUEST_ENABLE, ticket)] and out.wheel_speeds_rad_s == (0.0, 0.0)
    assert rig.state() == State.FAULT and rig.machine.arming_ticket == ticket
    assert not rig.machine.odometry.seeded  # re-seeded: a drive that rebooted restarted its position
    out = rig.step()
    assert replies(out) == {ticket: Accepted({"ok": True, "state": "IDLE"})}
    assert rig.state() == State.IDLE and rig.machine.fault is None and rig.machine.arming_ticket is None


def test_re_arming_re_seeds_the_odometry_so_a_rebooted_drive_causes_no_jump() -> None:
    rig = Rig()
    rig.arm()
    rig.fault()
    rig.step(Reset())
    pose = rig.machine.pose
    rig.angles_rad = [1234.5, -987.0]  # both drives restarted their position counters on the bring-up
    rig.step()
    rig.step()
    assert rig.state() == State.IDLE and rig.machine.pose == pose


def test_reset_is_refused_while_re_arming_is_in_progress() -> None:
    rig = Rig()
    rig.arm()
    rig.fault()
    rig.step(Reset())
    out = rig.step(Reset(), st_r=status(armed=False, state="ARMING", alive_s=rig.t_s + 0.01))
    assert rejected(out, rig.tickets[0]) == "re-arming already in progress"
    assert out.calls == []


def test_reset_with_nothing_to_reset_says_so() -> None:
    rig = Rig()
    rig.arm()
    out = rig.step(Reset())
    assert reply(out, rig.tickets[0]) == Accepted({"ok": True, "state": "IDLE", "note": "nothing to reset"})
    assert out.calls == []


def test_a_reset_whose_re_arming_times_out_fails_with_the_cause() -> None:
    rig = Rig()
    rig.arm()
    rig.fault()
    rig.step(Reset())
    ticket = rig.tickets[0]
    for _ in range(200):
        out = rig.step(st_l=status(armed=False, state="IDLE", alive_s=rig.t_s + 0.01))
        if out.replies:
            break
    cause = "arming timed out after 1.0 s: left drive: not in closed loop (state IDLE)"
    assert replies(out) == {ticket: Rejected(cause)}
    assert out.calls == STOP_CALLS and rig.state() == State.FAULT and rig.machine.fault == cause
    assert rig.machine.startup_failure is None  # only a start-up failure ends the daemon


def test_an_estop_while_re_arming_holds_estop_and_fails_the_pending_reset() -> None:
    rig = Rig()
    rig.arm()
    rig.step(EStop())
    rig.step(Reset())
    ticket = rig.tickets[0]
    out = rig.step(EStop(), st_r=status(armed=False, state="ARMING", alive_s=rig.t_s + 0.01))
    assert out.replies == [(ticket, Rejected("e-stop requested")),
                           (rig.tickets[0], Accepted({"ok": True, "state": "ESTOP"}))]
    assert out.calls == STOP_CALLS
    for _ in range(100):
        out = rig.step()
        assert rig.state() == State.ESTOP and out.calls == []


def test_reset_then_estop_in_one_step_stops_after_requesting_enable() -> None:
    rig = Rig()
    rig.arm()
    rig.fault()
    out = rig.step(Reset(), EStop())
    reset_ticket, estop_ticket = rig.tickets
    assert out.calls == [DriveCall(DriveAction.REQUEST_ENABLE, reset_ticket), *STOP_CALLS]
    assert out.replies == [(reset_ticket, Pending()), (reset_ticket, Rejected("e-stop requested")),
                           (estop_ticket, Accepted({"ok": True, "state": "ESTOP"}))]
    assert rig.state() == State.ESTOP


def test_a_failed_bring_up_aborts_arming_and_fails_that_reset() -> None:
    rig = Rig()
    rig.arm()
    rig.fault()
    rig.step(Reset())
    ticket = rig.tickets[0]
    reason = "reset: OSError: bus down"
    assert rig.machine.abort_arming(ticket, reason) == (ticket, Rejected(reason))
    assert rig.machine.arming_since_s is None and rig.machine.arming_ticket is None
    assert rig.machine.counters["command_errors"] == 1
    out = rig.step()
    assert rig.state() == State.FAULT and out.replies == []


# ---------------------------------------------------------------------------- command rejections
class _BadSource:
    def build(self, start_pose: tuple[float, float, float], *speed_and_limits: object) -> Trajectory:
        raise TrajectoryError("radius: expected a number > 0, got -1")


class _BrokenSource:
    def build(self, start_pose: tuple[float, float, float], *speed_and_limits: object) -> Trajectory:
        raise ZeroDivisionError("float division by zero")


def test_commands_are_rejected_with_a_reason_and_change_nothing() -> None:
    rig = Rig()
    out = rig.step(CmdVel(0.1, 0.0, 0.0))
    assert rejected(out, rig.tickets[0]) == "robot is STARTING, not armed"
    rig.step()
    rig.fault()
    cause = rig.machine.fault
    out = rig.step(line(), CmdVel(0.1, 0.0, rig.t_s))
    for ticket in rig.tickets:
        assert rejected(out, ticket) == f"robot is in FAULT ({cause}); send reset first"
    assert rig.state() == State.FAULT and rig.machine.counters.get("command_errors", 0) == 0


def test_a_trajectory_that_cannot_be_built_is_rejected_naming_the_field() -> None:
    rig = Rig()
    rig.arm()
    out = rig.step(StartTrajectory(_BadSource()))
    assert rejected(out, rig.tickets[0]) == "trajectory: radius: expected a number > 0, got -1"
    assert rig.state() == State.IDLE


def test_a_trajectory_is_refused_without_feedback_even_when_armed() -> None:
    rig = Rig()
    rig.arm()
    out = rig.step(line(), fb_l=None)
    assert rejected(out, rig.tickets[0]) == "robot is IDLE, not armed"
    assert rig.state() == State.FAULT  # and the missing feedback faults in the same step


def test_a_bad_or_unknown_command_is_rejected_and_never_breaks_the_step() -> None:
    rig = Rig()
    rig.arm()
    out = rig.step(SetPose(math.nan, 0.0, 0.0), StartTrajectory(_BrokenSource()), "reset")  # type: ignore[arg-type]
    bad_pose, broken, unknown = rig.tickets
    assert rejected(out, bad_pose) == "pose: ValueError: pose: expected finite numbers, got (nan, 0.0, 0.0)"
    assert rejected(out, broken) == "trajectory: ZeroDivisionError: float division by zero"
    assert rejected(out, unknown) == "unknown command 'reset'"
    assert rig.machine.counters["command_errors"] == 2  # the unknown one is a plain rejection
    assert rig.state() == State.IDLE and out.wheel_speeds_rad_s == (0.0, 0.0)


def test_a_prebuilt_trajectory_is_handed_over_unchanged() -> None:
    traj = hold_at((0.5, 0.0, 0.0))
    rig = Rig()
    rig.arm()
    rig.step(StartTrajectory(PrebuiltTrajectory(traj)))
    assert rig.machine.trajectory is traj


# ---------------------------------------------------------------------------- no stale command after a fault
def test_no_setpoint_or_trajectory_held_before_a_fault_is_applied_after_re_arming() -> None:
    rig = Rig(cmd_vel_timeout_s=0.0)
    rig.arm()
    rig.step(CmdVel(0.3, 0.0, rig.t_s))
    rig.fault()
    rig.step(Reset())
    out = rig.step()
    assert rig.state() == State.IDLE and out.wheel_speeds_rad_s == (0.0, 0.0)
    for _ in range(10):
        assert rig.step().wheel_speeds_rad_s == (0.0, 0.0)


def test_a_command_applied_just_before_a_fault_in_the_same_step_is_dropped_with_it() -> None:
    rig = Rig(cmd_vel_timeout_s=0.0)
    rig.arm()
    out = rig.step(CmdVel(0.3, 0.0, rig.t_s), fb_r=WheelFeedback(0.0, 0.0, rig.t_s - 1.0))
    assert reply(out, rig.tickets[0]) == Accepted({"ok": True})
    assert rig.state() == State.FAULT and rig.machine.cmd_vel is None
    assert out.calls == STOP_CALLS and out.wheel_speeds_rad_s == (0.0, 0.0)


def test_a_trajectory_queued_at_start_up_does_not_survive_an_estop() -> None:
    rig = Rig()
    rig.step(line())
    rig.step(EStop())
    rig.step(Reset())
    rig.step()
    assert rig.state() == State.IDLE and rig.machine.trajectory is None


# ---------------------------------------------------------------------------- STOPPING
def test_shutdown_zeroes_disables_and_refuses_what_is_queued() -> None:
    rig = Rig()
    rig.arm()
    rig.step(line())
    out = rig.step(Stop(), Reset(), shutdown=True)
    assert rig.state() == State.STOPPING and out.stopped and out.state_changed
    assert out.calls == STOP_CALLS and out.wheel_speeds_rad_s is None
    assert out.replies == [(t, Rejected("the daemon is shutting down")) for t in rig.tickets]
    assert out.sample.state == "STOPPING" and out.sample.right_cmd_rad_s == 0.0
    assert rig.machine.counters["faults"] == 0


def test_shutdown_fails_a_pending_reset() -> None:
    rig = Rig()
    rig.arm()
    rig.fault()
    rig.step(Reset())
    ticket = rig.tickets[0]
    out = rig.step(shutdown=True)
    assert out.replies == [(ticket, Rejected("the daemon is shutting down"))]
    assert rig.state() == State.STOPPING


@pytest.mark.parametrize("state", ["STARTING", "IDLE", "TELEOP", "FAULT", "ESTOP"])
def test_shutdown_from_every_other_state_ends_in_stopping(state: str) -> None:
    rig = Rig()
    rig.step()
    if state != "STARTING":
        rig.step()
    if state == "TELEOP":
        rig.step(CmdVel(0.1, 0.0, rig.t_s))
    elif state == "FAULT":
        rig.fault()
    elif state == "ESTOP":
        rig.step(EStop())
    assert rig.state() == state
    out = rig.step(shutdown=True)
    assert rig.state() == State.STOPPING and out.calls == STOP_CALLS and out.stopped
    assert out.wheel_speeds_rad_s is None
