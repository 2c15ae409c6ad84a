"""The state machine's commands: each one applied at the start of a step, in arrival order. Pure.

A command is either accepted (reply data), rejected (a reason; nothing changed) or, for a
reset that starts arming, pending until the step in which arming ends. A command that raises
anything else is rejected too and counted in `command_errors`: a bad command never takes the
control loop down.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from wmr_drive.core.state_machine_types import (
    ARMED_STATES,
    COMMAND_NAMES,
    WHEEL_TEST_MAX_RIM_SPEED_M_S,
    Accepted,
    CmdVel,
    CommandError,
    CycleInputs,
    EStop,
    Pending,
    QueuedCommand,
    Rejected,
    Reply,
    Reset,
    SetPose,
    StartTrajectory,
    State,
    Stop,
    WheelTest,
)
from wmr_drive.core.tracking import tracking_errors
from wmr_drive.core.trajectories import TrajectoryError, decelerate

if TYPE_CHECKING:
    from wmr_drive.core.state_machine import StateMachine

__all__ = ["apply_command"]


def apply_command(machine: StateMachine, queued: QueuedCommand, inputs: CycleInputs) -> Reply:
    """Apply one command; the reply for its ticket (Pending: a later step answers it)."""
    command = queued.command
    try:
        return _dispatch(machine, queued, inputs)
    except CommandError as exc:
        return Rejected(str(exc))
    except Exception as exc:  # a bad command must never take the control loop down
        machine.counters["command_errors"] = machine.counters.get("command_errors", 0) + 1
        if queued.ticket == machine.arming_ticket:
            machine.arming_ticket = None
            machine.arming_since_s = None
        name = COMMAND_NAMES.get(type(command), type(command).__name__)
        return Rejected(f"{name}: {type(exc).__name__}: {exc}")


def _dispatch(machine: StateMachine, queued: QueuedCommand, inputs: CycleInputs) -> Reply:
    command = queued.command
    if isinstance(command, StartTrajectory):
        return _start_trajectory(machine, command, inputs)
    if isinstance(command, Stop):
        machine.pending_trajectory = None  # a trajectory queued during start-up must not start
        return _stop(machine, inputs)
    if isinstance(command, EStop):
        machine.enter_fault("e-stop requested", State.ESTOP)
        return _ok(machine)
    if isinstance(command, Reset):
        return _reset(machine, queued.ticket, inputs)
    if isinstance(command, SetPose):
        if machine.state in (State.TRACKING, State.TELEOP, State.STARTING):
            # The reference lives in the odometry frame: moving the frame under it would lurch.
            raise CommandError(f"pose: not while {machine.state}; send stop first")
        machine.odometry.reset(command.x_m, command.y_m, command.theta_rad)
        if machine.localizer is not None:  # the controller is back on odometry until the next fix
            machine.localizer.set_pose(command.x_m, command.y_m, command.theta_rad)
        return Accepted({"ok": True, "x_m": command.x_m, "y_m": command.y_m, "theta_rad": command.theta_rad})
    if isinstance(command, CmdVel):
        if machine.state not in ARMED_STATES:
            raise CommandError(machine.not_armed_reason())
        machine.cmd_vel = command
        machine.trajectory = None
        machine.stopping = False
        machine.set_state(State.TELEOP)
        return Accepted({"ok": True})
    if isinstance(command, WheelTest):
        return _wheel_test(machine, command)
    raise CommandError(f"unknown command {command!r}")


def _wheel_test(machine: StateMachine, command: WheelTest) -> Reply:
    """Per-wheel speeds as a teleop setpoint: finite, within the wheel speed limit and at most
    WHEEL_TEST_MAX_RIM_SPEED_M_S at the rim (the configured radius of each wheel)."""
    if machine.state not in ARMED_STATES:
        raise CommandError(machine.not_armed_reason())
    g = machine.geometry
    for name, speed_rad_s, radius_m in (("right", command.right_rad_s, g.right_radius_m),
                                        ("left", command.left_rad_s, g.left_radius_m)):
        if not math.isfinite(speed_rad_s):
            raise CommandError(f"wheel_test: {name} speed must be a finite number")
        if abs(speed_rad_s) > machine.params.wheel_speed_limit_rad_s:
            raise CommandError(f"wheel_test: |{name}| {speed_rad_s} rad/s exceeds the wheel speed limit "
                               f"{machine.params.wheel_speed_limit_rad_s} rad/s")
        if abs(speed_rad_s) * radius_m > WHEEL_TEST_MAX_RIM_SPEED_M_S + 1e-9:
            raise CommandError(f"wheel_test: the {name} rim would move at {abs(speed_rad_s) * radius_m:.3f} m/s, "
                               f"more than {WHEEL_TEST_MAX_RIM_SPEED_M_S} m/s")
    machine.cmd_vel = command
    machine.trajectory = None
    machine.stopping = False
    machine.set_state(State.TELEOP)
    return Accepted({"ok": True})


def _ok(machine: StateMachine) -> Accepted:
    return Accepted({"ok": True, "state": machine.state.value})


def _start_trajectory(machine: StateMachine, command: StartTrajectory, inputs: CycleInputs) -> Reply:
    fb_r, fb_l = inputs.right_feedback, inputs.left_feedback
    starting = machine.state == State.STARTING
    if not starting and (machine.state not in ARMED_STATES or fb_r is None or fb_l is None):
        raise CommandError(machine.not_armed_reason())
    try:
        # From the current pose (a circle starts tangent to it) and speed (no speed step).
        v_m_s, omega_rad_s = (0.0, 0.0) if fb_r is None or fb_l is None else \
            machine.geometry.forward(fb_r.speed_rad_s, fb_l.speed_rad_s)
        traj = command.source.build(machine.pose, machine.motion, v_m_s, omega_rad_s)
    except TrajectoryError as exc:
        raise CommandError(f"trajectory: {exc}") from None
    if starting:
        machine.pending_trajectory = traj
        return Accepted({"ok": True, "state": machine.state.value, "queued": True})
    assert fb_r is not None and fb_l is not None
    machine.begin_trajectory(traj, inputs.now_s, fb_r, fb_l)
    return Accepted({"ok": True, "state": machine.state.value, "kind": traj.kind, "duration_s": traj.duration_s})


# A stop follows the path being tracked only while the robot is on it; a robot held back
# (blocked wheel, lagging, pushed) is stopped from its measured state instead, so that a stop
# never drives it towards a reference that has run ahead.
STOP_ALONG_PATH_MAX_DISTANCE_M = 0.05
STOP_ALONG_PATH_MAX_SPEED_ERROR_M_S = 0.05


def _stop(machine: StateMachine, inputs: CycleInputs) -> Reply:
    """Decelerate to rest at the motion limits, then IDLE: along the path being followed while the
    robot is on it, else (and in TELEOP) from the measured speed along the current arc. The reply
    says how long the deceleration takes (`stop_s`, 0 when already at rest)."""
    if machine.state not in ARMED_STATES:
        return _ok(machine)
    if isinstance(machine.cmd_vel, WheelTest):
        machine.cmd_vel = None  # IDLE: the limiter ramps both wheels to zero, no controller involved
        machine.set_state(State.IDLE)
        return Accepted({"ok": True, "state": machine.state.value, "stop_s": 0.0})
    fb_r, fb_l = inputs.right_feedback, inputs.left_feedback
    if machine.state in (State.TRACKING, State.TELEOP) and fb_r is not None and fb_l is not None:
        v_m_s, omega_rad_s = machine.geometry.forward(fb_r.speed_rad_s, fb_l.speed_rad_s)
        traj, t_s = machine.trajectory, inputs.now_s - machine.trajectory_t0_s
        if machine.state == State.TRACKING and traj is not None and t_s < traj.duration_s:
            ref = traj.sample(t_s)
            err = tracking_errors(*machine.pose, ref)
            if (err.distance_m <= STOP_ALONG_PATH_MAX_DISTANCE_M
                    and abs(v_m_s - ref.v_m_s) <= STOP_ALONG_PATH_MAX_SPEED_ERROR_M_S):
                machine.trajectory = traj.stopping(t_s, machine.motion)  # same time base: no controller restart
                machine.stopping = True
                return _stopping(machine, machine.trajectory.duration_s - t_s)
        # The wheel commands ramp down from what the wheels do now, not from the last command: a
        # blocked wheel (measured 0) gets zero at once instead of a slow ramp from full speed.
        if math.isfinite(fb_r.speed_rad_s) and math.isfinite(fb_l.speed_rad_s):  # else this step faults
            machine.limiter.reset(fb_r.speed_rad_s, fb_l.speed_rad_s)
        stop = decelerate(machine.pose, v_m_s, omega_rad_s, machine.motion)
        if stop.duration_s > 0.0:
            machine.begin_trajectory(stop, inputs.now_s, fb_r, fb_l)
            machine.stopping = True
            return _stopping(machine, stop.duration_s)
    machine.trajectory = None
    machine.cmd_vel = None
    machine.stopping = False
    machine.set_state(State.IDLE)  # at rest (or holding a pose): nothing to decelerate
    return Accepted({"ok": True, "state": machine.state.value, "stop_s": 0.0})


def _stopping(machine: StateMachine, stop_s: float) -> Accepted:
    return Accepted({"ok": True, "state": machine.state.value, "stopping": True, "stop_s": stop_s})


def _reset(machine: StateMachine, ticket: int, inputs: CycleInputs) -> Reply:
    if machine.state not in (State.FAULT, State.ESTOP):
        return Accepted({"ok": True, "state": machine.state.value, "note": "nothing to reset"})
    if machine.arming_since_s is not None:
        raise CommandError("re-arming already in progress")
    cause = machine.live_fault_cause(inputs)
    if cause is not None:
        raise CommandError(f"cannot reset: {cause}")
    machine.arming_ticket = ticket
    machine.request_enable(inputs.now_s, ticket)
    return Pending()  # answered when arming completes or fails
