"""The pure state machine: every state and transition that docs/architecture.md names ("States:") and
every fault path (the reset rules, rejections and STOPPING follow in test_state_machine_reset.py).

No drives, no ports, no clock: each test hands `StateMachine.step` the readings of one cycle and
checks what the step asks the loop to do. Readings are fresh and both drives armed and alive
unless a test says otherwise.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path
from typing import Any

import pytest

from drivers.base import DriveStatus, WheelFeedback
from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.core.state_machine import (
    STATES,
    Accepted,
    CmdVel,
    Command,
    CoreParams,
    CycleInputs,
    CycleOutputs,
    DriveAction,
    DriveCall,
    EStop,
    QueuedCommand,
    Rejected,
    Reply,
    SetPose,
    StartTrajectory,
    State,
    StateMachine,
    Stop,
)
from wmr_drive.runtime.trajectory_specs import parse_trajectory

REPO = Path(__file__).resolve().parents[2]
GEOMETRY = DiffDriveGeometry(wheel_radius_m=0.1, track_half_width_m=0.25)
STOP_CALLS = [DriveCall(DriveAction.FORGET_COMMANDS), DriveCall(DriveAction.ZERO), DriveCall(DriveAction.DISABLE)]
ENABLE = DriveCall(DriveAction.REQUEST_ENABLE)
LINE = {"kind": "line", "start": [0, 0], "end": [1, 0], "speed": 0.2}
FRESH: Any = object()  # a reading stamped now (feedback), or armed and alive now (status)


def params(**overrides: Any) -> CoreParams:
    base = CoreParams(
        rate_hz=100.0, controller="kanayama", gains={}, feedforward=False, compensator="reference",
        wheel_speed_limit_rad_s=20.0, wheel_accel_limit_rad_s2=100.0, linear_speed_limit_m_s=1.5,
        angular_speed_limit_rad_s=6.0, feedback_timeout_s=0.05, heartbeat_timeout_s=0.3,
        cmd_vel_timeout_s=0.5, arm_timeout_s=1.0, loop_stall_timeout_s=0.2,
    )
    return dataclasses.replace(base, **overrides)


def line() -> StartTrajectory:
    return StartTrajectory(parse_trajectory(LINE))


class Rig:
    """Steps one StateMachine at 100 Hz; wheel angles follow the commanded speeds."""

    def __init__(self, **overrides: Any) -> None:
        self.machine = StateMachine(params(**overrides), GEOMETRY)
        self.t_s = 0.0
        self.last_t_s: float | None = None
        self.angles_rad = [0.0, 0.0]
        self.speeds_rad_s = [0.0, 0.0]
        self.tickets: list[int] = []
        self._next_ticket = 0

    def reading(self, wheel: int, value: Any) -> WheelFeedback | None:
        if value is FRESH:
            return WheelFeedback(self.angles_rad[wheel], self.speeds_rad_s[wheel], self.t_s)
        return value  # type: ignore[no-any-return]

    def status(self, value: Any) -> DriveStatus:
        if value is FRESH:
            return DriveStatus(armed=True, state="CLOSED_LOOP", error_code=0, error_text="", alive_stamp_s=self.t_s)
        return value  # type: ignore[no-any-return]

    def step(self, *commands: Command, dt_s: float = 0.01, fb_r: Any = FRESH, fb_l: Any = FRESH,
             st_r: Any = FRESH, st_l: Any = FRESH, shutdown: bool = False) -> CycleOutputs:
        if self.last_t_s is not None:
            self.t_s = round(self.t_s + dt_s, 9)
        gap_s = None if self.last_t_s is None else self.t_s - self.last_t_s
        inputs = CycleInputs(self.t_s, gap_s, self.reading(0, fb_r), self.reading(1, fb_l),
                             self.status(st_r), self.status(st_l), shutdown)
        queued = []
        self.tickets = []
        for command in commands:
            self._next_ticket += 1
            self.tickets.append(self._next_ticket)
            queued.append(QueuedCommand(self._next_ticket, command))
        out = self.machine.step(inputs, queued)
        self.last_t_s = self.t_s
        if out.wheel_speeds_rad_s is not None:
            self.speeds_rad_s = list(out.wheel_speeds_rad_s)
        for i in (0, 1):
            self.angles_rad[i] += self.speeds_rad_s[i] * 0.01
        return out

    def state(self) -> State:
        return self.machine.state

    def arm(self) -> None:
        self.step()  # requests enable
        out = self.step()
        assert self.machine.state == State.IDLE and out.state_changed

    def fault(self) -> None:
        self.step(fb_r=WheelFeedback(0.0, 0.0, self.t_s - 1.0))
        assert self.machine.state == State.FAULT


def replies(out: CycleOutputs) -> dict[int, Reply]:
    return dict(out.replies)


def reply(out: CycleOutputs, ticket: int) -> Reply:
    return replies(out)[ticket]


def rejected(out: CycleOutputs, ticket: int) -> str:
    answer = reply(out, ticket)
    assert isinstance(answer, Rejected), answer
    return answer.reason


def status(*, armed: bool = True, state: str = "CLOSED_LOOP", code: int = 0, text: str = "",
           alive_s: float | None = 0.0) -> DriveStatus:
    return DriveStatus(armed=armed, state=state, error_code=code, error_text=text, alive_stamp_s=alive_s)


# ---------------------------------------------------------------------------- the state list itself
def test_the_states_are_exactly_those_the_docs_name() -> None:
    text = (REPO / "docs" / "architecture.md").read_text(encoding="utf-8")
    start = text.index("States:")
    paragraph = text[start:text.index("\n#", start)]  # to the next heading
    named = set(re.findall(r"`([A-Z]+)`", paragraph))
    assert named == {s.value for s in State} == set(STATES)


def test_a_state_compares_and_serialises_as_its_name() -> None:
    assert State.FAULT == "FAULT" and f"{State.ESTOP}" == "ESTOP"
    assert json.dumps({"state": State.TELEOP}) == '{"state": "TELEOP"}'
    assert STATES == ("STARTING", "IDLE", "TRACKING", "TELEOP", "FAULT", "ESTOP", "STOPPING")


# ---------------------------------------------------------------------------- STARTING
def test_the_first_step_requests_enable_and_sends_zero() -> None:
    rig = Rig()
    out = rig.step()
    assert rig.state() == State.STARTING
    assert out.calls == [ENABLE] and out.wheel_speeds_rad_s == (0.0, 0.0)
    assert out.sample.state == "STARTING" and out.replies == [] and not out.stopped


def test_readiness_is_not_judged_in_the_step_that_requested_enable() -> None:
    rig = Rig()
    rig.step()  # the statuses already say armed: they were read before the request
    assert rig.state() == State.STARTING
    out = rig.step()
    assert rig.state() == State.IDLE and out.state_changed and out.calls == []
    assert out.wheel_speeds_rad_s == (0.0, 0.0)


def test_starting_waits_while_a_drive_has_not_confirmed_closed_loop() -> None:
    rig = Rig()
    rig.step()
    for _ in range(50):
        out = rig.step(st_l=status(armed=False, state="ARMING", alive_s=rig.t_s))
        assert out.calls == [] and out.wheel_speeds_rad_s == (0.0, 0.0)
    assert rig.state() == State.STARTING and rig.machine.fault is None


@pytest.mark.parametrize(
    ("overrides", "cause"),
    [
        ({"st_r": status(armed=False, state="IDLE", code=0x40, text="MOTOR_FAILED")},
         "right drive: error 0x00000040 (MOTOR_FAILED), state IDLE"),
        ({"st_l": status(armed=False, state="UNKNOWN", alive_s=None)}, "left drive: no heartbeat received"),
        ({"st_r": status(armed=False, state="IDLE")}, "right drive: not in closed loop (state IDLE)"),
        ({"fb_l": None}, "left wheel: no feedback received"),
    ],
    ids=["drive-error", "no-heartbeat", "not-closed-loop", "no-feedback"],
)
def test_arming_at_start_up_times_out_naming_the_root_cause(overrides: dict[str, Any], cause: str) -> None:
    rig = Rig()
    rig.step()
    for _ in range(200):  # times out 1.01 s after the request (more than arm_timeout_s)
        if "st_r" in overrides or "st_l" in overrides:
            overrides = {k: dataclasses.replace(v, alive_stamp_s=rig.t_s + 0.01)
                         if isinstance(v, DriveStatus) and v.alive_stamp_s is not None else v
                         for k, v in overrides.items()}
        out = rig.step(**overrides)
        if rig.state() != State.STARTING:
            break
    assert rig.t_s == pytest.approx(1.01)
    expected = f"arming timed out after 1.0 s: {cause}"
    assert rig.state() == State.FAULT and rig.machine.fault == expected
    assert rig.machine.startup_failure == expected
    assert out.calls == STOP_CALLS and out.wheel_speeds_rad_s == (0.0, 0.0)
    assert rig.machine.counters["faults"] == 1


def test_an_estop_during_start_up_waits_for_reset_and_is_not_a_start_up_failure() -> None:
    rig = Rig()
    rig.step()
    out = rig.step(EStop())
    assert reply(out, rig.tickets[0]) == Accepted({"ok": True, "state": "ESTOP"})
    assert out.calls == STOP_CALLS
    for _ in range(200):  # armed readings: arming was abandoned, nothing re-arms
        out = rig.step()
        assert out.calls == [] and rig.state() == State.ESTOP
    assert rig.machine.startup_failure is None and rig.machine.fault == "e-stop requested"


def test_a_trajectory_sent_during_start_up_is_queued_and_starts_once_armed() -> None:
    rig = Rig()
    rig.step()
    out = rig.step(line())
    assert reply(out, rig.tickets[0]) == Accepted({"ok": True, "state": "STARTING", "queued": True})
    assert rig.state() == State.TRACKING  # the same step saw both drives armed
    assert rig.machine.trajectory is not None and rig.machine.trajectory.kind == "line"
    assert rig.machine.pending_trajectory is None


def test_stop_during_start_up_cancels_the_queued_trajectory() -> None:
    rig = Rig()
    out = rig.step(line())
    assert isinstance(reply(out, rig.tickets[0]), Accepted)
    out = rig.step(Stop())
    assert reply(out, rig.tickets[0]) == Accepted({"ok": True, "state": "STARTING"})  # as it was when applied
    assert rig.state() == State.IDLE and rig.machine.trajectory is None  # armed in the same step


@pytest.mark.parametrize("state", ["STARTING", "TRACKING", "TELEOP"])
def test_setting_the_pose_is_refused_while_starting_or_moving(state: str) -> None:
    rig = Rig()
    if state != "STARTING":
        rig.arm()
        rig.step(line() if state == "TRACKING" else CmdVel(0.1, 0.0, rig.t_s))
    assert rig.state() == state
    out = rig.step(SetPose(1.0, 2.0, 0.0))
    assert rejected(out, rig.tickets[0]) == f"pose: not while {state}; send stop first"
    assert rig.machine.pose != (1.0, 2.0, 0.0)


# ---------------------------------------------------------------------------- IDLE, TRACKING, TELEOP
def test_idle_tracking_and_back_to_idle_on_stop() -> None:
    rig = Rig()
    rig.arm()
    out = rig.step(line())
    # 1 m at 0.2 m/s with 0.5 m/s² ramps at both ends: 1 / 0.2 + 0.2 / 0.5 = 5.4 s.
    assert reply(out, rig.tickets[0]) == Accepted({"ok": True, "state": "TRACKING", "kind": "line",
                                                   "duration_s": pytest.approx(5.4)})
    assert out.state_changed and rig.state() == State.TRACKING
    for _ in range(20):
        out = rig.step()
    assert out.wheel_speeds_rad_s is not None and min(out.wheel_speeds_rad_s) > 0.0  # driving forward
    assert out.sample.x_ref_m > 0.0 and out.sample.state == "TRACKING"
    progress = rig.machine.trajectory_progress()
    assert progress is not None and progress[0] == "line" and 0.0 < progress[1] < 1.0
    out = rig.step(Stop())
    # A stop decelerates along the path at 0.5 m/s² (0.2 s into the ramp the reference moves at
    # 0.1 m/s: 0.2 s to rest), still TRACKING, then IDLE.
    stop = reply(out, rig.tickets[0])
    assert isinstance(stop, Accepted) and stop.data["state"] == "TRACKING"
    assert 0.0 < stop.data["stop_s"] <= 0.2 / 0.5 + 1e-9
    assert out.wheel_speeds_rad_s is not None and min(out.wheel_speeds_rad_s) > 0.0  # decelerating within limits
    steps = 0
    while rig.state() == State.TRACKING and steps < 100:
        out = rig.step()
        steps += 1
    assert rig.state() == State.IDLE and rig.machine.trajectory is None
    assert steps * 0.01 <= stop.data["stop_s"] + 0.02  # IDLE once the reference is at rest
    for _ in range(100):
        out = rig.step()
    assert out.wheel_speeds_rad_s == (0.0, 0.0)


def test_teleop_follows_cmd_vel_and_falls_back_to_idle_when_setpoints_stop() -> None:
    rig = Rig(cmd_vel_timeout_s=0.1)
    rig.arm()
    out = rig.step(CmdVel(0.2, 0.0, rig.t_s + 0.01))
    assert reply(out, rig.tickets[0]) == Accepted({"ok": True})
    assert rig.state() == State.TELEOP and out.wheel_speeds_rad_s is not None
    assert out.wheel_speeds_rad_s[0] == pytest.approx(out.wheel_speeds_rad_s[1]) and out.wheel_speeds_rad_s[0] > 0
    for _ in range(10):  # 0.1 s after the stamp: still following
        out = rig.step()
    assert rig.state() == State.TELEOP
    out = rig.step()
    assert rig.state() == State.IDLE and out.state_changed and rig.machine.cmd_vel is None


def test_a_zero_cmd_vel_timeout_never_times_out() -> None:
    rig = Rig(cmd_vel_timeout_s=0.0)
    rig.arm()
    rig.step(CmdVel(0.1, 0.1, rig.t_s))
    for _ in range(300):
        rig.step()
    assert rig.state() == State.TELEOP


def test_cmd_vel_takes_over_from_a_trajectory_and_a_trajectory_from_cmd_vel() -> None:
    rig = Rig()
    rig.arm()
    rig.step(line())
    rig.step(CmdVel(0.1, 0.0, rig.t_s))
    assert rig.state() == State.TELEOP and rig.machine.trajectory is None
    rig.step(line())
    assert rig.state() == State.TRACKING and rig.machine.cmd_vel is None
    rig.step(Stop())  # decelerates along the path, then IDLE
    for _ in range(100):
        rig.step()
    assert rig.state() == State.IDLE


def test_setting_the_pose_while_idle_moves_the_odometry_frame() -> None:
    rig = Rig()
    rig.arm()
    out = rig.step(SetPose(1.0, -2.0, 0.5))
    assert reply(out, rig.tickets[0]) == Accepted({"ok": True, "x_m": 1.0, "y_m": -2.0, "theta_rad": 0.5})
    assert rig.machine.pose == (1.0, -2.0, 0.5)
    assert (out.sample.x_m, out.sample.x_ref_m) == (1.0, 1.0)  # nothing tracked: the reference is the pose


def test_odometry_steps_only_when_both_wheels_reported_since_the_last_step() -> None:
    rig = Rig()
    rig.arm()
    rig.step(CmdVel(0.2, 0.0, rig.t_s))
    for _ in range(10):
        rig.step()
    x0 = rig.machine.pose[0]
    assert x0 > 0.0
    stale = WheelFeedback(rig.angles_rad[0], rig.speeds_rad_s[0], rig.t_s)  # the right wheel goes quiet
    for _ in range(3):  # within the 50 ms feedback timeout: still armed, the left wheel keeps reporting
        rig.step(fb_r=stale)
        assert rig.state() == State.TELEOP
    assert rig.machine.pose[0] == x0
    rig.step()  # both wheels again: the whole increment since the last step counts
    assert rig.machine.pose[0] > x0


# ---------------------------------------------------------------------------- faults
@pytest.mark.parametrize(
    ("kwargs", "cause"),
    [
        ({"fb_r": lambda t: WheelFeedback(0.0, 0.0, t - 0.06)}, "right wheel: feedback lost (60 ms old, limit 50 ms)"),
        ({"fb_l": lambda t: None}, "left wheel: no feedback received"),
        ({"st_l": lambda t: status(alive_s=t - 0.31)}, "left drive: heartbeat missing for 0.31 s (limit 0.30 s)"),
        ({"st_r": lambda t: status(armed=False, state="IDLE", code=0x40, text="MOTOR_FAILED", alive_s=t)},
         "right drive: error 0x00000040 (MOTOR_FAILED), state IDLE"),
        ({"st_l": lambda t: status(armed=False, state="IDLE", alive_s=t)},
         "left drive: not in closed loop (state IDLE)"),
        ({"fb_r": lambda t: WheelFeedback(math.nan, 0.0, t)},
         "right wheel: non-finite feedback (angle nan, speed 0.0)"),
        ({"fb_l": lambda t: WheelFeedback(0.0, math.inf, t)},
         "left wheel: non-finite feedback (angle 0.0, speed inf)"),
        ({"dt_s": 0.3}, "control loop stalled for 0.300 s (limit 0.200 s)"),
    ],
    ids=["feedback-lost", "feedback-missing", "heartbeat-lost", "drive-error", "left-closed-loop",
         "nan-angle", "inf-speed", "loop-stall"],
)
@pytest.mark.parametrize("state", ["IDLE", "TRACKING", "TELEOP"])
def test_every_armed_fault_zeroes_and_disables_in_the_same_step(kwargs: dict[str, Any], cause: str, state: str) -> None:
    rig = Rig()
    rig.arm()
    rig.step(line() if state == "TRACKING" else (CmdVel(0.2, 0.0, rig.t_s) if state == "TELEOP" else Stop()))
    for _ in range(5):
        rig.step()
    assert rig.state() == state
    t_next = round(rig.t_s + kwargs.get("dt_s", 0.01), 9)
    out = rig.step(**{k: (v(t_next) if callable(v) else v) for k, v in kwargs.items()})
    assert rig.state() == State.FAULT and rig.machine.fault == cause and out.state_changed
    assert out.calls == STOP_CALLS and out.wheel_speeds_rad_s == (0.0, 0.0)
    assert out.sample.right_cmd_rad_s == 0.0 and out.sample.left_cmd_rad_s == 0.0 and out.sample.state == "FAULT"
    assert rig.machine.counters["faults"] == 1 and rig.machine.startup_failure is None
    assert rig.machine.trajectory is None and rig.machine.cmd_vel is None
    out = rig.step()  # FAULT keeps sending zero and publishing, and never re-arms by itself
    assert out.calls == [] and out.wheel_speeds_rad_s == (0.0, 0.0) and rig.state() == State.FAULT


def test_a_non_finite_controller_output_faults_and_never_reaches_a_wheel() -> None:
    rig = Rig()
    rig.arm()
    out = rig.step(CmdVel(math.nan, 0.0, rig.t_s))  # the loop's own validation refuses this; the machine still copes
    assert rig.state() == State.FAULT
    assert rig.machine.fault == "controller output: non-finite wheel command (right=nan, left=nan)"
    assert out.calls == STOP_CALLS and out.wheel_speeds_rad_s is None  # zero went out with the stop calls
    assert out.sample.right_cmd_rad_s == 0.0


def test_a_stall_is_not_judged_while_arming_but_is_in_the_step_that_arms() -> None:
    rig = Rig()
    rig.step()
    rig.step(dt_s=0.5, st_r=status(armed=False, state="ARMING", alive_s=0.5))  # a slow start-up cycle
    assert rig.state() == State.STARTING
    rig.step()
    assert rig.state() == State.IDLE
    rig = Rig()
    rig.step()
    rig.step(dt_s=0.5)  # the drives armed, but the loop was blind for 0.5 s
    assert rig.state() == State.FAULT and rig.machine.fault == "control loop stalled for 0.500 s (limit 0.200 s)"
