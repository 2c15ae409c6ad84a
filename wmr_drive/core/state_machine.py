"""The daemon's state machine: one `step(inputs, commands) -> outputs` per control cycle. Pure.

States (docs/architecture.md, "States:", and docs/safety.md): STARTING (arming the drives) -> IDLE / TRACKING /
TELEOP (armed) -> FAULT / ESTOP (zero sent, drives IDLE, still reading and publishing) ->
STOPPING (shutdown). The machine owns odometry, the controller, the limiter, the active and
the queued trajectory, the arming timer, the fault text and the counters. It does no I/O and
reads no clock: the loop passes what it read (`CycleInputs`) and carries out what the step
returns (`CycleOutputs`), in order.

One step, as the loop did it before the split: odometry (only when both wheels reported
since the last step), the commands in arrival order, arming, the safety checks of the armed
states, then the controller and the limiter (armed) or zero (not armed). Any lost feedback,
lost heartbeat, drive error, non-finite value, loop stall or e-stop zeroes both wheels in
the same step, then disables both drives; the machine re-arms only on a reset once the
cause is gone, and forgets every command, trajectory and setpoint it held.

A link not connected (core/link_watch.py) faults in the step it is seen; once it is back the
drives get zero and disable again and a reset waits until both reported. A reported reboot
faults and re-seeds the odometry, as does an impossible wheel angle step (core/wheel_jumps.py).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from drivers.base import WheelFeedback
from wmr_drive.core import state_machine_localization as sm_loc
from wmr_drive.core.controllers import make_controller
from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.core.limits import Limiter
from wmr_drive.core.link_watch import LinkWatch
from wmr_drive.core.localization import Localizer
from wmr_drive.core.odometry import Odometry
from wmr_drive.core.safety import SafetyLimits, arming_failure, refusal, wheel_fault
from wmr_drive.core.samples import CycleSample
from wmr_drive.core.state_machine_commands import apply_command
from wmr_drive.core.state_machine_types import (
    ARMED_STATES,
    STATES,
    Accepted,
    CmdVel,
    Command,
    CommandError,
    CoreParams,
    CycleInputs,
    CycleOutputs,
    DriveAction,
    DriveCall,
    EStop,
    Pending,
    PrebuiltTrajectory,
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
from wmr_drive.core.tracking import TrackingErrors, tracking_errors
from wmr_drive.core.trajectories import MotionLimits, Reference, Trajectory
from wmr_drive.core.wheel_jumps import JumpGuard

# The typed values are defined in state_machine_types; importing them from here is the usual way.
__all__ = [  # noqa: RUF022 (grouped: constants, commands and replies, step values, the machine)
    "ARMED_STATES", "STATES", "State",
    "CmdVel", "Command", "CommandError", "EStop", "PrebuiltTrajectory", "Reset", "SetPose", "StartTrajectory", "Stop",
    "Accepted", "Pending", "QueuedCommand", "Rejected", "Reply",
    "CoreParams", "CycleInputs", "CycleOutputs", "DriveAction", "DriveCall", "StateMachine",
]

_STOP_CALLS = (
    DriveCall(DriveAction.FORGET_COMMANDS),  # nothing queued before the fault may go out after it
    DriveCall(DriveAction.ZERO),
    DriveCall(DriveAction.DISABLE),
)


class StateMachine:
    """States, commands and safety of the daemon, stepped once per control cycle."""

    def __init__(self, params: CoreParams, geometry: DiffDriveGeometry) -> None:
        self.params = params
        self.geometry = geometry
        self.period_s = 1.0 / params.rate_hz
        self.safety = SafetyLimits(params.feedback_timeout_s, params.heartbeat_timeout_s)
        self.odometry = Odometry(geometry)
        self.odometry.reset(*params.start_pose)
        self.controller = make_controller(
            params.controller, geometry, params.gains,
            feedforward=params.feedforward, compensator=params.compensator,
        )
        self.limiter = Limiter(
            geometry,
            params.wheel_speed_limit_rad_s,
            params.wheel_accel_limit_rad_s2,
            params.linear_speed_limit_m_s,
            params.angular_speed_limit_rad_s,
        )
        # How hard references move; turning on the spot at accel / l_a moves each rim at accel too.
        accel_m_s2 = params.linear_accel_limit_m_s2
        self.motion = MotionLimits(accel_m_s2, params.angular_speed_limit_rad_s,
                                   accel_m_s2 / geometry.track_half_width_m)
        self.stopping = False  # TRACKING a deceleration to rest (cmd/stop): IDLE once at rest
        self.state = State.STARTING
        self.fault: str | None = None
        self.startup_failure: str | None = None  # set when arming at start-up failed (not by an e-stop)
        self.counters: dict[str, int] = {"faults": 0, "commands": 0}
        self.now_s: float | None = None  # the last step's now_s
        self.cmd_vel: CmdVel | WheelTest | None = None
        self.trajectory: Trajectory | None = None
        self.trajectory_t0_s = 0.0
        self.pending_trajectory: Trajectory | None = None  # queued during STARTING
        self.arming_since_s: float | None = None
        self.arming_ticket: int | None = None  # the reset answered when arming ends
        self._odo_stamps = (-math.inf, -math.inf)  # feedback stamps of the last odometry step
        self._errors: TrackingErrors | None = None  # this step's tracking errors, when a reference was tracked
        self._right_cmd_rad_s = 0.0
        self._left_cmd_rad_s = 0.0
        self._out = CycleOutputs()  # the step being built
        self._enable_requested = False  # in this step: its statuses predate the request
        # Localization (CoreParams.localization set): the fused pose and the estimated geometry.
        self.localizer = None if params.localization is None else Localizer(
            params.localization, geometry, params.start_pose)
        self.lost_since_s: float | None = None  # TRACKING held since then: the filter is lost
        self.trajectory_start: tuple[float, float, float] | None = None  # wheel angles, heading at start
        self.links = LinkWatch()
        self.jumps = JumpGuard(params.wheel_speed_limit_rad_s)
        self._jump: str | None = None  # this step's wheel angle jump, when one was seen

    # ------------------------------------------------------------------ the step
    def step(self, inputs: CycleInputs, commands: Sequence[QueuedCommand] = ()) -> CycleOutputs:
        """One control cycle: from what the loop read and the commands it took, what it must do."""
        self._out = out = CycleOutputs()
        self._enable_requested = False
        gap_s = inputs.gap_s
        dt_s = self.period_s if gap_s is None else gap_s
        if not 0.0 < dt_s <= 5.0 * self.period_s:
            dt_s = self.period_s  # first cycle, or a stall: never integrate a huge step
        self.now_s = inputs.now_s
        if inputs.shutdown:
            self._shut_down(commands)
            self._fill_sample(out.sample, inputs, None)
            return out

        self._watch_links_and_reboots(inputs)
        self._update_odometry(inputs.right_feedback, inputs.left_feedback)
        if self.localizer is not None:
            sm_loc.localize(self, self.localizer, inputs, dt_s)
        for queued in commands:
            out.replies.append((queued.ticket, apply_command(self, queued, inputs)))
        if self.state == State.STARTING or self.arming_since_s is not None:
            self._step_arming(inputs)
        if self.state in ARMED_STATES:
            cause = self._armed_fault(inputs)
            if cause is not None:
                self.enter_fault(cause)

        ref = None
        self._errors = None
        if self.state in ARMED_STATES:
            ref = self._update_armed(inputs, dt_s)
        else:
            # Not armed: keep sending zero, which also feeds the drives' watchdogs.
            self._right_cmd_rad_s = 0.0
            self._left_cmd_rad_s = 0.0
            out.wheel_speeds_rad_s = (0.0, 0.0)
        self._fill_sample(out.sample, inputs, ref)
        return out

    def _shut_down(self, commands: Sequence[QueuedCommand]) -> None:
        why = "the daemon is shutting down"
        for queued in commands:
            self._out.replies.append((queued.ticket, Rejected(why)))
        if self.arming_ticket is not None:
            self._out.replies.append((self.arming_ticket, Rejected(why)))
            self.arming_ticket = None
        self.stop_drives()
        self.set_state(State.STOPPING)
        self._out.stopped = True

    def _watch_links_and_reboots(self, inputs: CycleInputs) -> None:
        """Faults, re-synchronisation and odometry re-seeding for links and rebooted drives."""
        events = self.links.update(inputs.links, inputs.now_s, inputs.right_status, inputs.left_status)
        if events.rebooted:
            self.odometry.reseed()  # its position counter restarted: the next readings seed, no jump
        if events.came_back:
            self.stop_drives()  # re-synchronise: zero and disable go out over the rebuilt link
        if events.cause is not None and (
            self.state in ARMED_STATES or self.state == State.STARTING or self.arming_since_s is not None
        ):
            self.enter_fault(events.cause)

    def _update_odometry(self, fb_r: WheelFeedback | None, fb_l: WheelFeedback | None) -> None:
        """Integrate only when both wheels have reported since the last step, so both increments
        span the same time: a silent wheel must never count as a wheel standing still. A missed
        frame then folds two periods into one step. A wheel angle step no wheel can turn
        (core/wheel_jumps.py) re-seeds instead."""
        self._jump = None
        if fb_r is None or fb_l is None or not finite_feedback(fb_r) or not finite_feedback(fb_l):
            return
        if fb_r.stamp_s <= self._odo_stamps[0] or fb_l.stamp_s <= self._odo_stamps[1]:
            return
        self._odo_stamps = (fb_r.stamp_s, fb_l.stamp_s)
        self._jump = self.jumps.check(fb_r, fb_l, seeded=self.odometry.seeded)
        if self._jump is not None:
            self.counters["encoder_jumps"] = self.counters.get("encoder_jumps", 0) + 1
            self.odometry.reseed()
        self.odometry.update(fb_r.angle_rad, fb_l.angle_rad)
        if self.localizer is not None and self.now_s is not None:
            self.localizer.on_wheels(self.now_s, fb_r.angle_rad, fb_l.angle_rad)

    def _armed_fault(self, inputs: CycleInputs) -> str | None:
        gap_s = inputs.gap_s
        limit_s = self.params.loop_stall_timeout_s
        if gap_s is not None and gap_s > limit_s:
            # Feedback is stamped when the loop takes it in: after a stall it would look fresh.
            return f"control loop stalled for {gap_s:.3f} s (limit {limit_s:.3f} s)"
        now_s = inputs.now_s
        return wheel_fault("right", now_s, inputs.right_feedback, inputs.right_status, self.safety) or wheel_fault(
            "left", now_s, inputs.left_feedback, inputs.left_status, self.safety
        ) or self._jump  # a drive that says it rebooted explains a jump better

    def _update_armed(self, inputs: CycleInputs, dt_s: float) -> Reference | None:
        fb_r, fb_l = inputs.right_feedback, inputs.left_feedback
        assert fb_r is not None and fb_l is not None  # checked by the armed fault check
        now_s = inputs.now_s
        x, y, th = self.pose
        ref = None
        if self.state == State.TELEOP:
            cmd = self.cmd_vel
            timeout_s = self.params.cmd_vel_timeout_s
            if cmd is None or (timeout_s > 0.0 and now_s - cmd.stamp_s > timeout_s):
                self.cmd_vel = None
                self.set_state(State.IDLE)  # the limiter decelerates within its limits
                want_r, want_l = 0.0, 0.0
            else:
                want_r, want_l = cmd.wheel_speeds(self.geometry)  # a wheel test: its own wheel speeds
        elif self.state == State.TRACKING and self.trajectory is not None:
            held = self.localizer is not None and sm_loc.hold_while_lost(self, self.localizer, now_s)
            t_now_s = self.lost_since_s if held and self.lost_since_s is not None else now_s  # lost: waits
            t_s = t_now_s - self.trajectory_t0_s
            if self.stopping and t_s >= self.trajectory.duration_s:
                self.stopping = False  # at rest: the stop is done
                self.trajectory = None
                self.set_state(State.IDLE)
                return self._update_armed(inputs, dt_s)
            ref = self.trajectory.sample(t_s, period_s=self.period_s)  # a: the mean over the next period (feed-forward)
            if self.localizer is not None:  # after a re-anchoring the reference starts from rest
                sm_loc.ramp_reference(self, self.localizer, ref, now_s, dt_s)
            err = tracking_errors(x, y, th, ref)
            self._errors = err  # published this step: computed once
            if held:
                want_r, want_l = sm_loc.lost_wheel_speeds(self, now_s)  # zero or the heading probe; it waits
            else:
                ang_r, ang_l = fb_r.angle_rad, fb_l.angle_rad
                if self.localizer is not None:  # the controller's wheel travel follows the fused heading
                    ang_r, ang_l = sm_loc.controller_wheel_angles(self, self.localizer, ang_r, ang_l, th)
                want_r, want_l = self.controller.update(
                    dt_s, (x, y, th), ref, err, ang_r, ang_l, fb_r.speed_rad_s, fb_l.speed_rad_s,
                )
        else:
            want_r, want_l = 0.0, 0.0
        out = self.limiter.apply(want_r, want_l, dt_s)
        if out.fault is not None:
            self.enter_fault(f"controller output: {out.fault}")
            return ref
        self.controller.notify_applied(out.right_rad_s, out.left_rad_s)
        self._right_cmd_rad_s = out.right_rad_s
        self._left_cmd_rad_s = out.left_rad_s
        self._out.wheel_speeds_rad_s = (out.right_rad_s, out.left_rad_s)
        return ref

    # ------------------------------------------------------------------ arming
    def request_enable(self, now_s: float, ticket: int | None = None) -> None:
        """Start arming now: both drives get the bring-up sequence; `ticket` is answered when it ends."""
        self.arming_since_s = now_s
        if self.state != State.STARTING:
            self.odometry.reseed()  # a drive that rebooted restarted its position: no jump
            if self.localizer is not None:
                self.localizer.reseed()
        self._enable_requested = True
        self._out.calls.append(DriveCall(DriveAction.REQUEST_ENABLE, ticket))

    def _step_arming(self, inputs: CycleInputs) -> None:
        now_s = inputs.now_s
        if self.arming_since_s is None:
            self.request_enable(now_s)
            return
        if self._enable_requested:
            return  # this step's statuses were read before the request: a drive drops `armed` on it
        fb_r, fb_l = inputs.right_feedback, inputs.left_feedback
        st_r, st_l = inputs.right_status, inputs.left_status
        # A drive that definitively refused its bring-up fails arming now, not at the timeout.
        refused = refusal("right", st_r) or refusal("left", st_l)
        if refused is not None:
            self.enter_fault(f"arming failed: {refused}")
            return
        ready = (
            st_r.armed and st_l.armed
            and wheel_fault("right", now_s, fb_r, st_r, self.safety) is None
            and wheel_fault("left", now_s, fb_l, st_l, self.safety) is None
        )
        if ready:
            assert fb_r is not None and fb_l is not None
            self._armed(now_s, fb_r, fb_l)
            return
        if now_s - self.arming_since_s > self.params.arm_timeout_s:
            self.arming_since_s = None
            # Root cause first: a drive's refusal or error explains a missing heartbeat or feedback.
            wheels = (("right", fb_r, st_r), ("left", fb_l, st_l))
            why = arming_failure(now_s, wheels, self.safety) or "drives did not confirm closed loop"
            self.enter_fault(f"arming timed out after {self.params.arm_timeout_s:.1f} s: {why}")

    def _armed(self, now_s: float, fb_r: WheelFeedback, fb_l: WheelFeedback) -> None:
        self.arming_since_s = None
        self.fault = None
        self.limiter.reset(0.0, 0.0)
        if self.pending_trajectory is not None:
            self.begin_trajectory(self.pending_trajectory, now_s, fb_r, fb_l)
            self.pending_trajectory = None
        else:
            self.set_state(State.IDLE)
        if self.arming_ticket is not None:
            self._out.replies.append((self.arming_ticket, Accepted({"ok": True, "state": self.state.value})))
            self.arming_ticket = None

    def abort_arming(self, ticket: int, reason: str) -> tuple[int, Rejected]:
        """The loop could not send the bring-up this reset asked for: arming stops, the reset fails."""
        if self.arming_ticket == ticket:
            self.arming_ticket = None
            self.arming_since_s = None
        self.counters["command_errors"] = self.counters.get("command_errors", 0) + 1
        return (ticket, Rejected(reason))

    # ------------------------------------------------------------------ faults and stops
    def enter_fault(self, cause: str, state: State = State.FAULT) -> None:
        """Zero both wheels in this same step, then disable both drives; any arming is abandoned."""
        self.stop_drives()
        if self.arming_since_s is not None or self.arming_ticket is not None:
            self.arming_since_s = None
            if self.arming_ticket is not None:
                self._out.replies.append((self.arming_ticket, Rejected(cause)))
                self.arming_ticket = None
        if self.state == State.STARTING and state == State.FAULT:
            self.startup_failure = cause  # an e-stop during start-up is not a failure: it waits for reset
        self.fault = cause
        self.trajectory = None
        self.pending_trajectory = None
        self.cmd_vel = None
        self.counters["faults"] += 1
        self.set_state(state)

    def stop_drives(self) -> None:
        """Forget queued commands, zero, then disable, both drives (the loop makes each call exception-safe)."""
        self._right_cmd_rad_s = 0.0
        self._left_cmd_rad_s = 0.0
        self._out.calls.extend(_STOP_CALLS)
        self.limiter.reset(0.0, 0.0)

    # ------------------------------------------------------------------ helpers for the commands
    def begin_trajectory(self, traj: Trajectory, now_s: float, fb_r: WheelFeedback, fb_l: WheelFeedback) -> None:
        self.controller.start(traj, self.pose, fb_r.angle_rad, fb_l.angle_rad)
        self.trajectory_start = (fb_r.angle_rad, fb_l.angle_rad, self.pose[2])
        self.stopping = False
        self.trajectory = traj
        self.trajectory_t0_s = now_s
        self.lost_since_s = None
        self.cmd_vel = None
        self.set_state(State.TRACKING)

    def set_state(self, state: State) -> None:
        if state != self.state:
            self.state = state
            self._out.state_changed = True
        if state != State.TRACKING:
            self.stopping = False  # a deceleration to rest only exists while TRACKING

    @property
    def pose(self) -> tuple[float, float, float]:
        """The pose the controller uses (x_m, y_m, theta_rad): odometry, or the fused one (localization)."""
        odo = (self.odometry.x_m, self.odometry.y_m, self.odometry.theta_rad)
        return odo if self.localizer is None else self.localizer.pose(odo)

    def not_armed_reason(self) -> str:
        if self.state in (State.FAULT, State.ESTOP):
            return f"robot is in {self.state} ({self.fault}); send reset first"
        return f"robot is {self.state}, not armed"

    def live_fault_cause(self, inputs: CycleInputs) -> str | None:
        """A cause that is still present (errors are cleared by re-arming, so only liveness counts).

        A link that is down, latched or not re-synchronised yet blocks a reset; a rebooted drive
        needs no heartbeat or feedback yet (the reset configures it again, then arming checks both)."""
        blocker = self.links.reset_blocker()
        if blocker is not None:
            return blocker
        now_s = inputs.now_s
        for name, fb, st in (
            ("right", inputs.right_feedback, inputs.right_status),
            ("left", inputs.left_feedback, inputs.left_status),
        ):
            if st.rebooted:
                continue  # it may not even send heartbeats until the reset's bring-up configures them
            if st.alive_stamp_s is None or now_s - st.alive_stamp_s > self.safety.heartbeat_timeout_s:
                return f"{name} drive: heartbeat missing"
            if fb is None or now_s - fb.stamp_s > self.safety.feedback_timeout_s:
                return f"{name} wheel: feedback lost"
            if not finite_feedback(fb):
                return f"{name} wheel: non-finite feedback"
        return None

    def trajectory_progress(self) -> tuple[str, float] | None:
        """(kind, progress 0..1) of the trajectory being tracked, or None."""
        traj = self.trajectory
        now_s = self.now_s
        if traj is None or now_s is None:
            return None
        return traj.kind, traj.progress(now_s - self.trajectory_t0_s)

    # ------------------------------------------------------------------ the published values
    def _fill_sample(self, s: CycleSample, inputs: CycleInputs, ref: Reference | None) -> None:
        """The step's sample (a fresh one per step: published samples are never written again)."""
        x, y, th = self.pose
        s.t_s, s.state = inputs.now_s, self.state.value
        s.x_m, s.y_m, s.theta_rad = x, y, th
        fb_r, fb_l = inputs.right_feedback, inputs.left_feedback
        if fb_r is not None and fb_l is not None:
            s.right_rad_s, s.right_angle_rad = fb_r.speed_rad_s, fb_r.angle_rad
            s.left_rad_s, s.left_angle_rad = fb_l.speed_rad_s, fb_l.angle_rad
            s.v_m_s, s.omega_rad_s = self.geometry.forward(fb_r.speed_rad_s, fb_l.speed_rad_s)
        s.right_cmd_rad_s = self._right_cmd_rad_s
        s.left_cmd_rad_s = self._left_cmd_rad_s
        if ref is not None:
            err = self._errors if self._errors is not None else tracking_errors(x, y, th, ref)
            s.x_ref_m, s.y_ref_m, s.theta_ref_rad = ref.x_m, ref.y_m, ref.theta_rad
            s.v_ref_m_s, s.omega_ref_rad_s = ref.v_m_s, ref.omega_rad_s
            s.along_track_m, s.cross_track_m = err.along_track_m, err.cross_track_m
            s.distance_m, s.heading_rad = err.distance_m, err.heading_rad
        else:
            s.x_ref_m, s.y_ref_m, s.theta_ref_rad = x, y, th
        if self.localizer is not None:
            sm_loc.fill_localization(self, self.localizer, s)


def finite_feedback(fb: WheelFeedback) -> bool:
    return math.isfinite(fb.angle_rad) and math.isfinite(fb.speed_rad_s)
