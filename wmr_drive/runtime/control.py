"""The daemon's control core: one `cycle(now_s)` = read -> update -> write, plus its commands.

`ControlCore` owns the state machine (STARTING, IDLE, TRACKING, TELEOP, FAULT, ESTOP,
STOPPING), odometry, the active trajectory, the controller, the limiter and the safety checks.
It never reads a clock for control: the runner passes `now_s` (monotonic seconds in real
time, simulated seconds in lock-step). Commands arrive from any thread through a queue and are
applied at the start of the next cycle, so the control state is only ever touched by the
control thread. Validation (parsing trajectories, bounds) happens on the caller's thread.

Safety (see supervisor.py): any lost feedback, lost heartbeat, drive error, non-finite value
or e-stop zeroes both wheels in the same cycle, then sets both drives IDLE; the core then
keeps reading and publishing in FAULT/ESTOP and re-arms only on an explicit reset once the
cause is gone.
"""

from __future__ import annotations

import math
import queue
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, InvalidStateError
from dataclasses import dataclass
from threading import Event
from typing import Any

from drivers.base import DriveStatus, Port, WheelDrive, WheelFeedback
from wmr_drive.core.controllers import make_controller
from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.core.limits import Limiter
from wmr_drive.core.odometry import Odometry
from wmr_drive.core.safety import SafetyLimits, arming_failure, refusal, wheel_fault
from wmr_drive.core.tracking import tracking_errors
from wmr_drive.core.trajectories import Trajectory, TrajectoryError, WaypointsSpec, hold_at, parse_trajectory
from wmr_drive.runtime.api import CommandError, CycleSample, StatusSnapshot
from wmr_drive.runtime.loop_stats import LoopStats

ARMED_STATES = frozenset({"IDLE", "TRACKING", "TELEOP"})


@dataclass(frozen=True, slots=True)
class CoreParams:
    """Plain values the core needs, taken from the config by the entry point."""

    rate_hz: float
    controller: str
    gains: Mapping[str, float]
    feedforward: bool
    compensator: str
    wheel_speed_limit_rad_s: float
    wheel_accel_limit_rad_s2: float
    linear_speed_limit_m_s: float
    angular_speed_limit_rad_s: float
    feedback_timeout_s: float
    heartbeat_timeout_s: float
    cmd_vel_timeout_s: float  # 0 disables the teleop timeout
    arm_timeout_s: float
    loop_stall_timeout_s: float = 0.2  # a gap between cycles longer than this faults (supervisor was blind)
    start_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)


class ControlCore:
    """The read -> update -> write cycle and the commands that steer it."""

    def __init__(
        self,
        params: CoreParams,
        geometry: DiffDriveGeometry,
        right: WheelDrive,
        left: WheelDrive,
        ports: Sequence[Port],
        *,
        clock: Callable[[], float] = time.monotonic,
        wall_clock: Callable[[], float] = time.time,
        running_config: Mapping[str, Any] | None = None,
    ) -> None:
        self.params = params
        self.geometry = geometry
        self.right = right
        self.left = left
        self.ports = tuple(ports)
        self._clock = clock  # stamps commands on arrival (cmd_vel timeout); same clock as now_s
        self._wall_clock = wall_clock
        self._running_config = dict(running_config or {})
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
        self.stats = LoopStats(params.rate_hz)
        self.state = "STARTING"
        self.fault: str | None = None
        self.startup_failure: str | None = None  # set when arming at start-up timed out
        self.state_changed = Event()
        self.sample_ready = Event()  # set after every cycle's sample: publishers wake on it
        self.stopped = Event()  # set once shutdown has sent zero and IDLE
        self._commands: queue.SimpleQueue[tuple[str, Any, Future[dict[str, Any]]]] = queue.SimpleQueue()
        self._cmd_vel: tuple[float, float, float] | None = None  # v_m_s, omega_rad_s, arrival time
        self._shutdown = Event()
        self._trajectory: Trajectory | None = None
        self._trajectory_t0_s = 0.0
        self._pending_trajectory: Trajectory | None = None
        self._arming_since_s: float | None = None
        self._arming_future: Future[dict[str, Any]] | None = None
        self._last_now_s: float | None = None
        self._seq = 0
        self._latest: CycleSample | None = None
        self._errors: Any = None  # this cycle's tracking errors, when a reference was tracked
        self._odo_stamps = (-math.inf, -math.inf)  # feedback stamps of the last odometry step
        self._right_cmd_rad_s = 0.0
        self._left_cmd_rad_s = 0.0
        self.counters: dict[str, int] = {"faults": 0, "commands": 0}

    # ------------------------------------------------------------------ the cycle
    def cycle(self, now_s: float) -> None:
        """One control period: read feedback, apply commands, update, check safety, write."""
        # read
        for port in self.ports:
            port.poll(now_s)
        fb_r = self.right.feedback()
        fb_l = self.left.feedback()
        gap_s = None if self._last_now_s is None else now_s - self._last_now_s
        dt_s = self.period_s if gap_s is None else gap_s
        if not 0.0 < dt_s <= 5.0 * self.period_s:
            dt_s = self.period_s  # first cycle, or a stall: never integrate a huge step
        self._last_now_s = now_s

        if self._shutdown.is_set():
            self._fail_queued_commands("the daemon is shutting down")
            self._stop_drives(now_s)
            for port in self.ports:
                port.end_cycle(now_s)
            self._set_state("STOPPING")
            self.stopped.set()
            self._publish(now_s, fb_r, fb_l, None)
            return

        self._update_odometry(now_s, fb_r, fb_l)
        self._drain_commands(now_s, fb_r, fb_l)
        # Read after the commands: a reset may have re-requested arming in this very cycle.
        st_r = self.right.status()
        st_l = self.left.status()

        # update
        if self.state == "STARTING" or self._arming_since_s is not None:
            self._step_arming(now_s, fb_r, fb_l, st_r, st_l)

        if self.state in ARMED_STATES:
            cause = None
            if gap_s is not None and gap_s > self.params.loop_stall_timeout_s:
                # Feedback is stamped when the loop takes it in: after a stall it would look fresh.
                cause = f"control loop stalled for {gap_s:.3f} s (limit {self.params.loop_stall_timeout_s:.3f} s)"
            cause = cause or wheel_fault("right", now_s, fb_r, st_r, self.safety) or wheel_fault(
                "left", now_s, fb_l, st_l, self.safety
            )
            if cause is not None:
                self._enter_fault(cause, now_s)

        ref = None
        self._errors = None
        if self.state in ARMED_STATES:
            assert fb_r is not None and fb_l is not None  # checked by wheel_fault above
            ref = self._update_armed(now_s, dt_s, fb_r, fb_l)
        else:
            # Not armed: keep sending zero, which also feeds the drives' watchdogs.
            self._right_cmd_rad_s = 0.0
            self._left_cmd_rad_s = 0.0
            self.right.set_wheel_speed(0.0, now_s)
            self.left.set_wheel_speed(0.0, now_s)
        for port in self.ports:
            port.end_cycle(now_s)
        self._publish(now_s, fb_r, fb_l, ref)

    def _update_odometry(self, now_s: float, fb_r: WheelFeedback | None, fb_l: WheelFeedback | None) -> None:
        """Integrate only when both wheels have reported since the last step, so both increments
        span the same time: a silent wheel must never count as a wheel standing still. A missed
        frame then folds two periods into one step."""
        if fb_r is None or fb_l is None or not _finite_feedback(fb_r, fb_l):
            return
        if fb_r.stamp_s <= self._odo_stamps[0] or fb_l.stamp_s <= self._odo_stamps[1]:
            return
        self._odo_stamps = (fb_r.stamp_s, fb_l.stamp_s)
        self.odometry.update(fb_r.angle_rad, fb_l.angle_rad)

    def _update_armed(self, now_s: float, dt_s: float, fb_r: WheelFeedback, fb_l: WheelFeedback) -> Any:
        x, y, th = self.odometry.x_m, self.odometry.y_m, self.odometry.theta_rad
        ref = None
        if self.state == "TELEOP":
            cmd = self._cmd_vel
            timeout = self.params.cmd_vel_timeout_s
            if cmd is None or (timeout > 0.0 and now_s - cmd[2] > timeout):
                self._cmd_vel = None
                self._set_state("IDLE")  # the limiter decelerates within its limits
                want_r, want_l = 0.0, 0.0
            else:
                want_r, want_l = self.geometry.inverse(cmd[0], cmd[1])
        elif self.state == "TRACKING" and self._trajectory is not None:
            ref = self._trajectory.sample(now_s - self._trajectory_t0_s)
            err = tracking_errors(x, y, th, ref)
            self._errors = err  # published this cycle: computed once
            want_r, want_l = self.controller.update(
                dt_s, (x, y, th), ref, err,
                fb_r.angle_rad, fb_l.angle_rad, fb_r.speed_rad_s, fb_l.speed_rad_s,
            )
        else:
            want_r, want_l = 0.0, 0.0
        out = self.limiter.apply(want_r, want_l, dt_s)
        if out.fault is not None:
            self._enter_fault(f"controller output: {out.fault}", now_s)
            return ref
        self.controller.notify_applied(out.right_rad_s, out.left_rad_s)
        # write
        self._right_cmd_rad_s = out.right_rad_s
        self._left_cmd_rad_s = out.left_rad_s
        self.right.set_wheel_speed(out.right_rad_s, now_s)
        self.left.set_wheel_speed(out.left_rad_s, now_s)
        return ref

    def _step_arming(
        self, now_s: float, fb_r: WheelFeedback | None, fb_l: WheelFeedback | None,
        st_r: DriveStatus, st_l: DriveStatus,
    ) -> None:
        if self._arming_since_s is None:
            self._arming_since_s = now_s
            if self.state != "STARTING":
                self.odometry.reseed()  # a drive that rebooted restarted its position: no jump
            self.right.request_enable(now_s)
            self.left.request_enable(now_s)
            return
        # A drive that definitively refused its bring-up fails arming now, not at the timeout.
        refused = refusal("right", st_r) or refusal("left", st_l)
        if refused is not None:
            self._enter_fault(f"arming failed: {refused}", now_s)
            return
        ready = (
            st_r.armed and st_l.armed
            and wheel_fault("right", now_s, fb_r, st_r, self.safety) is None
            and wheel_fault("left", now_s, fb_l, st_l, self.safety) is None
        )
        if ready:
            self._arming_since_s = None
            self.fault = None
            self.limiter.reset(0.0, 0.0)
            assert fb_r is not None and fb_l is not None
            if self._pending_trajectory is not None:
                self._begin_trajectory(self._pending_trajectory, now_s, fb_r, fb_l)
                self._pending_trajectory = None
            else:
                self._set_state("IDLE")
            if self._arming_future is not None:
                _resolve(self._arming_future, {"ok": True, "state": self.state})
                self._arming_future = None
            return
        if now_s - self._arming_since_s > self.params.arm_timeout_s:
            self._arming_since_s = None
            # Root cause first: a drive's refusal or error explains a missing heartbeat or feedback.
            wheels = (("right", fb_r, st_r), ("left", fb_l, st_l))
            why = arming_failure(now_s, wheels, self.safety) or "drives did not confirm closed loop"
            self._enter_fault(f"arming timed out after {self.params.arm_timeout_s:.1f} s: {why}", now_s)

    def _enter_fault(self, cause: str, now_s: float, state: str = "FAULT") -> None:
        """Zero both wheels in this same cycle, then set both drives IDLE; any arming is abandoned."""
        self._stop_drives(now_s)
        if self._arming_since_s is not None or self._arming_future is not None:
            self._arming_since_s = None
            if self._arming_future is not None:
                _resolve(self._arming_future, CommandError(cause))
                self._arming_future = None
        if self.state == "STARTING" and state == "FAULT":
            self.startup_failure = cause  # an e-stop during start-up is not a failure: it waits for reset
        self.fault = cause
        self._trajectory = None
        self._pending_trajectory = None
        self._cmd_vel = None
        self.counters["faults"] += 1
        self._set_state(state)

    def _stop_drives(self, now_s: float) -> None:
        """Zero, then disable, both drives; one drive failing never keeps the other one moving."""
        self._right_cmd_rad_s = 0.0
        self._left_cmd_rad_s = 0.0
        for step in ("forget_commands", "zero", "disable"):
            for drive in (self.right, self.left):
                try:
                    if step == "forget_commands":
                        drive.forget_commands()
                    elif step == "zero":
                        drive.set_wheel_speed(0.0, now_s)
                    else:
                        drive.disable(now_s)
                except Exception:
                    self.counters["stop_errors"] = self.counters.get("stop_errors", 0) + 1
        self.limiter.reset(0.0, 0.0)

    def _begin_trajectory(self, traj: Trajectory, now_s: float, fb_r: WheelFeedback, fb_l: WheelFeedback) -> None:
        pose = (self.odometry.x_m, self.odometry.y_m, self.odometry.theta_rad)
        self.controller.start(traj, pose, fb_r.angle_rad, fb_l.angle_rad)
        self._trajectory = traj
        self._trajectory_t0_s = now_s
        self._cmd_vel = None
        self._set_state("TRACKING")

    def _set_state(self, state: str) -> None:
        if state != self.state:
            self.state = state
            self.state_changed.set()

    def _publish(self, now_s: float, fb_r: WheelFeedback | None, fb_l: WheelFeedback | None, ref: Any) -> None:
        odo = self.odometry
        self._seq += 1
        s = CycleSample(seq=self._seq, t_s=now_s, wall_time_s=self._wall_clock(),
                        x_m=odo.x_m, y_m=odo.y_m, theta_rad=odo.theta_rad, state=self.state)
        if fb_r is not None and fb_l is not None:
            s.right_rad_s, s.right_angle_rad = fb_r.speed_rad_s, fb_r.angle_rad
            s.left_rad_s, s.left_angle_rad = fb_l.speed_rad_s, fb_l.angle_rad
            s.v_m_s, s.omega_rad_s = self.geometry.forward(fb_r.speed_rad_s, fb_l.speed_rad_s)
        s.right_cmd_rad_s = self._right_cmd_rad_s
        s.left_cmd_rad_s = self._left_cmd_rad_s
        if ref is not None:
            err = self._errors if self._errors is not None else tracking_errors(odo.x_m, odo.y_m, odo.theta_rad, ref)
            s.x_ref_m, s.y_ref_m, s.theta_ref_rad = ref.x_m, ref.y_m, ref.theta_rad
            s.along_track_m, s.cross_track_m = err.along_track_m, err.cross_track_m
            s.distance_m, s.heading_rad = err.distance_m, err.heading_rad
        else:
            s.x_ref_m, s.y_ref_m, s.theta_ref_rad = odo.x_m, odo.y_m, odo.theta_rad
        self._latest = s  # reference swap: readers never see a half-written sample
        self.sample_ready.set()

    # ------------------------------------------------------------------ commands (control thread side)
    def _drain_commands(self, now_s: float, fb_r: WheelFeedback | None, fb_l: WheelFeedback | None) -> None:
        while True:
            try:
                name, arg, fut = self._commands.get_nowait()
            except queue.Empty:
                return
            self.counters["commands"] += 1
            if not fut.set_running_or_notify_cancel():  # the caller gave up (cancelled): not applied
                continue
            try:
                reply = self._apply_command(name, arg, now_s, fb_r, fb_l, fut)
            except CommandError as exc:
                _resolve(fut, exc)
                continue
            except Exception as exc:  # a bad command must never take the control loop down
                self.counters["command_errors"] = self.counters.get("command_errors", 0) + 1
                if fut is self._arming_future:
                    self._arming_future = None
                    self._arming_since_s = None
                _resolve(fut, CommandError(f"{name}: {type(exc).__name__}: {exc}"))
                continue
            if reply is not None:
                _resolve(fut, reply)

    def _fail_queued_commands(self, why: str) -> None:
        while True:
            try:
                _, _, fut = self._commands.get_nowait()
            except queue.Empty:
                break
            _resolve(fut, CommandError(why))
        if self._arming_future is not None:
            _resolve(self._arming_future, CommandError(why))
            self._arming_future = None

    def _apply_command(
        self, name: str, arg: Any, now_s: float,
        fb_r: WheelFeedback | None, fb_l: WheelFeedback | None, fut: Future[dict[str, Any]],
    ) -> dict[str, Any] | None:
        if name == "trajectory":
            if self.state != "STARTING" and (self.state not in ARMED_STATES or fb_r is None or fb_l is None):
                raise CommandError(self._not_armed_reason())
            try:
                traj = arg.build(self._pose())  # from the current pose (a circle starts tangent to it)
            except TrajectoryError as exc:
                raise CommandError(f"trajectory: {exc}") from None
            if self.state == "STARTING":
                self._pending_trajectory = traj
                return {"ok": True, "state": self.state, "queued": True}
            assert fb_r is not None and fb_l is not None
            self._begin_trajectory(traj, now_s, fb_r, fb_l)
            return {"ok": True, "state": self.state, "kind": traj.kind, "duration_s": traj.duration_s}
        if name == "stop":
            self._pending_trajectory = None  # a trajectory queued during start-up must not start
            if self.state in ARMED_STATES:
                self._trajectory = None
                self._cmd_vel = None
                self._set_state("IDLE")  # zero target: the limiter decelerates within its limits
            return {"ok": True, "state": self.state}
        if name == "estop":
            self._enter_fault("e-stop requested", now_s, state="ESTOP")
            return {"ok": True, "state": self.state}
        if name == "reset":
            if self.state not in ("FAULT", "ESTOP"):
                return {"ok": True, "state": self.state, "note": "nothing to reset"}
            if self._arming_since_s is not None:
                raise CommandError("re-arming already in progress")
            cause = self._live_fault_cause(now_s, fb_r, fb_l)
            if cause is not None:
                raise CommandError(f"cannot reset: {cause}")
            self._arming_future = fut
            self._arming_since_s = None
            self._step_arming(now_s, fb_r, fb_l, self.right.status(), self.left.status())
            return None  # answered when arming completes or times out
        if name == "pose":
            if self.state in ("TRACKING", "TELEOP", "STARTING"):
                # The reference lives in the odometry frame: moving the frame under it would lurch.
                raise CommandError(f"pose: not while {self.state}; send stop first")
            self.odometry.reset(*arg)
            return {"ok": True, "x_m": arg[0], "y_m": arg[1], "theta_rad": arg[2]}
        if name == "cmd_vel":
            if self.state not in ARMED_STATES:
                raise CommandError(self._not_armed_reason())
            self._cmd_vel = arg  # (v_m_s, omega_rad_s, arrival time on this clock)
            self._trajectory = None
            self._set_state("TELEOP")
            return {"ok": True}
        raise CommandError(f"unknown command {name!r}")

    def _pose(self) -> tuple[float, float, float]:
        return (self.odometry.x_m, self.odometry.y_m, self.odometry.theta_rad)

    def _not_armed_reason(self) -> str:
        if self.state in ("FAULT", "ESTOP"):
            return f"robot is in {self.state} ({self.fault}); send reset first"
        return f"robot is {self.state}, not armed"

    def _live_fault_cause(self, now_s: float, fb_r: WheelFeedback | None, fb_l: WheelFeedback | None) -> str | None:
        """A cause that is still present (errors are cleared by re-arming, so only liveness counts)."""
        for name, fb, drive in (("right", fb_r, self.right), ("left", fb_l, self.left)):
            st = drive.status()
            if st.alive_stamp_s is None or now_s - st.alive_stamp_s > self.safety.heartbeat_timeout_s:
                return f"{name} drive: heartbeat missing"
            if fb is None or now_s - fb.stamp_s > self.safety.feedback_timeout_s:
                return f"{name} wheel: feedback lost"
            if not _finite_feedback(fb, fb):
                return f"{name} wheel: non-finite feedback"
        return None

    # ------------------------------------------------------------------ commands (any thread)
    def submit(self, name: str, arg: Any = None) -> Future[dict[str, Any]]:
        """Queue a command for the control thread; the future resolves after it is applied."""
        fut: Future[dict[str, Any]] = Future()
        self._commands.put((name, arg, fut))
        return fut

    def validate_trajectory(self, spec: Mapping[str, Any]) -> Any:
        """Parse (and where possible build) a trajectory on the caller's thread, not the loop's."""
        try:
            parsed = parse_trajectory(spec, max_speed_m_s=self.params.linear_speed_limit_m_s,
                                      max_angular_speed_rad_s=self.params.angular_speed_limit_rad_s)
            if isinstance(parsed, WaypointsSpec):
                # Up to 10,000 points: build here. Absolute points need only the heading, to pick
                # the branch of each segment's heading nearest the robot's (stable over one cycle).
                return _Prebuilt(parsed.build((0.0, 0.0, self.odometry.theta_rad)))
            return parsed
        except TrajectoryError as exc:
            raise CommandError(f"trajectory: {exc}") from None

    def set_cmd_vel(self, v_m_s: float, omega_rad_s: float) -> Future[dict[str, Any]]:
        """Validate a teleop setpoint (here, on the caller's thread) and queue it, stamped on arrival."""
        if not (math.isfinite(v_m_s) and math.isfinite(omega_rad_s)):
            raise CommandError("cmd_vel: v_m_s and omega_rad_s must be finite numbers")
        if abs(v_m_s) > self.params.linear_speed_limit_m_s:
            raise CommandError(f"cmd_vel: |v_m_s| {v_m_s} exceeds limit {self.params.linear_speed_limit_m_s}")
        if abs(omega_rad_s) > self.params.angular_speed_limit_rad_s:
            raise CommandError(
                f"cmd_vel: |omega_rad_s| {omega_rad_s} exceeds limit {self.params.angular_speed_limit_rad_s}"
            )
        if self.state in ("FAULT", "ESTOP", "STARTING", "STOPPING"):
            raise CommandError(f"cmd_vel: {self._not_armed_reason()}")
        return self.submit("cmd_vel", (v_m_s, omega_rad_s, self._clock()))

    def request_shutdown(self) -> None:
        """Ask the next cycle to send zero and IDLE to both drives and stop."""
        self._shutdown.set()

    @property
    def shutdown_requested(self) -> bool:
        return self._shutdown.is_set()

    def emergency_stop_from_other_thread(self, now_s: float) -> None:
        """Last resort when the control thread is hung at shutdown: zero and IDLE from the caller's thread."""
        self._stop_drives(now_s)
        for port in self.ports:
            port.end_cycle(now_s)

    def latest_sample(self) -> CycleSample | None:
        return self._latest

    def trajectory_progress(self) -> tuple[str, float] | None:
        """(kind, progress 0..1) of the trajectory being tracked, or None."""
        traj = self._trajectory
        if traj is None or self._last_now_s is None:
            return None
        return traj.kind, traj.progress(self._last_now_s - self._trajectory_t0_s)

    def status(self) -> StatusSnapshot:
        progress = self.trajectory_progress()
        trajectory = None if progress is None else {"kind": progress[0], "progress": progress[1]}
        summary = self.stats.summary()
        drives: dict[str, dict[str, Any]] = {}
        for name, drive in (("right", self.right), ("left", self.left)):
            st = drive.status()
            drives[name] = {"state": st.state, "error": st.error_code, "error_text": st.error_text,
                            "armed": st.armed}
        counters = dict(self.counters)
        counters["overruns"] = self.stats.overruns
        for port in self.ports:
            for key, value in port.counters().items():
                counters[key] = counters.get(key, 0) + value
        return StatusSnapshot(
            state=self.state,
            fault=self.fault,
            controller=self.params.controller,
            trajectory=trajectory,
            loop={
                "rate_hz": self.params.rate_hz,
                "period_p50_ms": summary["period_p50_ms"],
                "lateness_p50_us": summary["lateness_p50_us"],
                "lateness_p99_us": summary["lateness_p99_us"],
                "lateness_max_us": summary["lateness_max_us"],
                "cycle_p50_us": summary["cycle_p50_us"],
                "cycle_p99_us": summary["cycle_p99_us"],
                "overruns": self.stats.overruns,
            },
            drives=drives,
            counters=counters,
        )

    def running_config(self) -> dict[str, Any]:
        return dict(self._running_config)

    def hold_still(self) -> Trajectory:
        return hold_at(self._pose())


class _Prebuilt:
    """A trajectory built off the control thread; build() hands it over unchanged."""

    __slots__ = ("trajectory",)

    def __init__(self, trajectory: Trajectory) -> None:
        self.trajectory = trajectory

    def build(self, start_pose: tuple[float, float, float]) -> Trajectory:
        return self.trajectory


def _resolve(fut: Future[dict[str, Any]], outcome: dict[str, Any] | BaseException) -> None:
    """Answer a command's future once; a cancelled or already answered one is left alone."""
    if fut.done():
        return
    try:
        if isinstance(outcome, BaseException):
            fut.set_exception(outcome)
        else:
            fut.set_result(outcome)
    except InvalidStateError:  # cancelled between the check and the answer
        pass


def _finite_feedback(a: WheelFeedback, b: WheelFeedback) -> bool:
    return (
        math.isfinite(a.angle_rad) and math.isfinite(a.speed_rad_s)
        and math.isfinite(b.angle_rad) and math.isfinite(b.speed_rad_s)
    )
