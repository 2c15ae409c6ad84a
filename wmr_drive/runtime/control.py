"""The daemon's control loop: one `cycle(now_s)` = read -> step the state machine -> write.

`ControlCore` is the I/O around the pure `StateMachine` (wmr_drive.core.state_machine): it polls
the ports, reads each drive's feedback and status, takes the commands queued from any thread,
calls the machine's step, carries out its drive calls and wheel speeds in order, ends the
cycle on every port, answers the commands' futures and publishes the cycle's sample. It never
reads a clock for control: the runner passes `now_s` (monotonic seconds in real time,
simulated seconds in lock-step). Validation (parsing trajectories, bounds) happens on the
caller's thread; the control state is only ever touched by the control thread.

Safety (see core/safety.py and core/state_machine.py): any lost feedback, lost heartbeat,
drive error, non-finite value or e-stop zeroes both wheels in the same cycle, then sets both
drives IDLE; the loop then keeps reading and publishing in FAULT/ESTOP and re-arms only on an
explicit reset once the cause is gone. The stop calls are exception-safe per drive: one drive
raising never keeps the other one moving (counted in `stop_errors`).
"""

from __future__ import annotations

import logging
import math
import queue
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, InvalidStateError
from threading import Event
from typing import Any

from drivers.base import Port, WheelDrive
from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.core.localization import LocalizationStatus, PoseFix
from wmr_drive.core.odometry import Odometry
from wmr_drive.core.samples import CycleSample, StatusSnapshot
from wmr_drive.core.state_machine import StateMachine
from wmr_drive.core.state_machine_types import (
    Accepted,
    CmdVel,
    Command,
    CommandError,
    CoreParams,
    CycleInputs,
    CycleOutputs,
    DriveAction,
    DriveCall,
    Pending,
    QueuedCommand,
    Rejected,
    Reply,
    State,
    TrajectorySource,
)
from wmr_drive.core.trajectories import Trajectory, TrajectoryError, hold_at
from wmr_drive.runtime.localization_view import calibration_reply, status_dict
from wmr_drive.runtime.loop_stats import LoopStats
from wmr_drive.runtime.trajectory_specs import PrebuiltWaypoints, WaypointsSpec, parse_trajectory
from wmr_drive.runtime.wakeups import FanOutEvent, SampleCall, SampleWakeups

__all__ = ["ControlCore", "CoreParams"]

log = logging.getLogger(__name__)

CommandFuture = Future[dict[str, Any]]
# A cycle applies at most this many pose fixes (each may replay up to history_s of ticks), the
# newest ones: a burst never makes one cycle late, and a source faster than that (or a flood) never
# builds a backlog that would turn every later fix into a stale one. The rest are counted
# (`dropped_fixes`), as are those beyond MAX_QUEUED_FIXES waiting between two cycles.
MAX_FIXES_PER_CYCLE = 4
MAX_QUEUED_FIXES = 64


class ControlCore:
    """The read -> step -> write cycle and the commands that steer it."""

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
        self.machine = StateMachine(params, geometry)
        self.period_s = self.machine.period_s
        self.stats = LoopStats(params.rate_hz)
        self.state_changed = FanOutEvent()  # set on every state change; follow() for another waiter
        self._wakeups = SampleWakeups(self.period_s)  # publishers, each woken at its own rate
        self.stopped = Event()  # set once shutdown has sent zero and IDLE
        self._commands: queue.SimpleQueue[tuple[Command, CommandFuture]] = queue.SimpleQueue()
        self._fixes: deque[PoseFix] = deque(maxlen=MAX_QUEUED_FIXES)  # append/popleft: thread-safe
        self._fixes_overflowed = 0  # dropped by submit_fix (any thread): the queue was full
        self._next_ticket = 0
        self._waiting: dict[int, CommandFuture] = {}  # pending replies (a reset: until arming ends)
        self._shutdown = Event()
        self._last_now_s: float | None = None
        self._seq = 0
        self._latest: CycleSample | None = None

    # ------------------------------------------------------------------ the machine's state, read-only
    @property
    def state(self) -> State:
        return self.machine.state

    @property
    def fault(self) -> str | None:
        return self.machine.fault

    @property
    def startup_failure(self) -> str | None:
        """Set when arming at start-up failed."""
        return self.machine.startup_failure

    @property
    def counters(self) -> dict[str, int]:
        return self.machine.counters

    @property
    def odometry(self) -> Odometry:
        return self.machine.odometry

    @property
    def clock(self) -> Callable[[], float]:
        """The loop's clock (the runner's now_s): command and fix stamps are on it."""
        return self._clock

    @property
    def wall_clock(self) -> Callable[[], float]:
        """UNIX time, as stamped on the samples."""
        return self._wall_clock

    # ------------------------------------------------------------------ the cycle
    def cycle(self, now_s: float) -> None:
        """One control period: read, take the commands, step, write, answer, publish."""
        for port in self.ports:
            port.poll(now_s)
        fb_r = self.right.feedback()
        fb_l = self.left.feedback()
        gap_s = None if self._last_now_s is None else now_s - self._last_now_s
        self._last_now_s = now_s
        shutdown = self._shutdown.is_set()
        commands, futures = self._take_commands(count=not shutdown)
        links = tuple([port.link_status() for port in self.ports])
        # By position (..., shutdown, fixes, links): keyword parsing was a third of building it.
        inputs = CycleInputs(now_s, gap_s, fb_r, fb_l, self.right.status(), self.left.status(), shutdown,
                             self._take_fixes(), links)
        out = self.machine.step(inputs, commands)
        late_replies = self._carry_out(out, now_s)
        for port in self.ports:
            port.end_cycle(now_s)
        if out.stopped:
            self.stopped.set()
        if out.state_changed:
            self.state_changed.set()
        if out.replies:
            self._answer(out.replies, futures)
        if late_replies:
            self._answer(late_replies, futures)
        self._publish(out.sample)

    def _take_commands(self, *, count: bool) -> tuple[list[QueuedCommand], dict[int, CommandFuture]]:
        """Everything queued so far, each with a ticket; a cancelled one (the caller gave up) is dropped."""
        commands: list[QueuedCommand] = []
        futures: dict[int, CommandFuture] = {}
        queued = self._commands
        while True:
            if queued.empty():  # this thread is the only reader: not empty means get_nowait has one
                return commands, futures
            command, fut = queued.get_nowait()
            if count:
                self.machine.counters["commands"] += 1
            if not fut.set_running_or_notify_cancel():  # cancelled: never applied
                continue
            self._next_ticket += 1
            commands.append(QueuedCommand(self._next_ticket, command))
            futures[self._next_ticket] = fut

    def _take_fixes(self) -> tuple[PoseFix, ...]:
        """The newest MAX_FIXES_PER_CYCLE queued fixes, oldest first; older ones are dropped and counted."""
        queued = self._fixes
        if not queued:  # most cycles
            return ()
        excess = len(queued) - MAX_FIXES_PER_CYCLE
        if excess > 0:
            for _ in range(excess):  # the only reader: these are there
                queued.popleft()
            counters = self.machine.counters
            counters["dropped_fixes"] = counters.get("dropped_fixes", 0) + excess
        return tuple(queued.popleft() for _ in range(min(len(queued), MAX_FIXES_PER_CYCLE)))

    def _carry_out(self, out: CycleOutputs, now_s: float) -> list[tuple[int, Reply]]:
        """The step's drive calls in order, then its wheel speeds; returns replies of resets that failed here."""
        late: list[tuple[int, Reply]] = []
        for call in out.calls:
            if call.action is DriveAction.REQUEST_ENABLE:
                failed = self._request_enable(call, now_s)
                if failed is not None:
                    late.append(failed)
            else:
                self._stop_call(call.action, now_s)
        if out.wheel_speeds_rad_s is not None:
            right_rad_s, left_rad_s = out.wheel_speeds_rad_s
            self.right.set_wheel_speed(right_rad_s, now_s)
            self.left.set_wheel_speed(left_rad_s, now_s)
        return late

    def _request_enable(self, call: DriveCall, now_s: float) -> tuple[int, Reply] | None:
        try:
            self.right.request_enable(now_s)
            self.left.request_enable(now_s)
        except Exception as exc:
            if call.ticket is None:
                raise  # start-up bring-up: the runner stops the drives and reports it
            # A reset asked for it: that reset fails, the loop runs on (a bad command never kills it).
            # One drive may have taken the bring-up before the other raised: stop both again now,
            # so that no drive is left enabled while the state says FAULT/ESTOP.
            for action in (DriveAction.FORGET_COMMANDS, DriveAction.ZERO, DriveAction.DISABLE):
                self._stop_call(action, now_s)
            return self.machine.abort_arming(call.ticket, f"reset: {type(exc).__name__}: {exc}")
        return None

    def _stop_call(self, action: DriveAction, now_s: float) -> None:
        """One stop action on both drives; one drive failing never keeps the other one moving."""
        for drive in (self.right, self.left):
            try:
                if action is DriveAction.FORGET_COMMANDS:
                    drive.forget_commands()
                elif action is DriveAction.ZERO:
                    drive.set_wheel_speed(0.0, now_s)
                else:
                    drive.disable(now_s)
            except Exception:
                counters = self.machine.counters
                counters["stop_errors"] = counters.get("stop_errors", 0) + 1

    def _answer(self, replies: list[tuple[int, Reply]], futures: dict[int, CommandFuture]) -> None:
        for ticket, reply in replies:
            fut = futures.pop(ticket, None)
            if fut is None:
                fut = self._waiting.pop(ticket, None)
            if fut is None:
                continue
            if isinstance(reply, Pending):
                self._waiting[ticket] = fut
            elif isinstance(reply, Accepted):
                _resolve(fut, reply.data)
            elif isinstance(reply, Rejected):
                _resolve(fut, CommandError(reply.reason))

    def _publish(self, sample: CycleSample) -> None:
        self._seq += 1
        sample.seq = self._seq
        sample.wall_time_s = self._wall_clock()
        self._latest = sample  # reference swap: readers never see a half-written sample
        self._wakeups.after_cycle(sample.t_s)

    def sample_event(self, period_s: float = 0.0) -> Event:
        """A new event the control thread sets after the first cycle at or after each multiple of
        `period_s` [s] of loop time (0: every cycle): a publisher at its own rate waits on it."""
        return self._wakeups.add(period_s)

    def sample_call(self, period_s: float, consumer: Callable[[CycleSample], None]) -> SampleCall:
        """Have the control thread itself call `consumer(sample)` with the first sample at or after
        each multiple of `period_s` [s] of loop time, after the cycle (in real time once the
        cycle's time is taken). For consumers that never block (the Zenoh puts, DROP): no thread to
        wake. An exception from it is counted (`sample_call_errors`) and logged, never raised into
        the loop. `remove_sample_call` ends the calls."""

        def call() -> None:
            sample = self._latest
            if sample is None:
                return
            try:
                consumer(sample)
            except Exception:
                counters = self.machine.counters
                counters["sample_call_errors"] = counters.get("sample_call_errors", 0) + 1
                log.exception("sample consumer %r failed", consumer)

        return self._wakeups.add_call(period_s, call)

    def remove_sample_call(self, call: SampleCall) -> None:
        """No more calls of a `sample_call` consumer (one running now on the control thread finishes)."""
        self._wakeups.remove(call)

    def defer_publisher_wakeups(self) -> None:
        """From now on `cycle` only notes which sample events are due; `wake_publishers` sets them
        (the real-time runner, once the cycle's time is taken)."""
        self._wakeups.deferred = True

    def wake_publishers(self) -> None:
        """Set the sample events the last cycle found due (after `defer_publisher_wakeups`)."""
        self._wakeups.flush()

    # ------------------------------------------------------------------ commands (any thread)
    def submit(self, command: Command) -> CommandFuture:
        """Queue a command for the control thread; the future resolves after it is applied."""
        fut: CommandFuture = Future()
        self._commands.put((command, fut))
        return fut

    def submit_fix(self, fix: PoseFix) -> None:
        """Queue a pose fix for the control thread (any thread; never blocks, never applied here).

        `fix.t_capture_s` is on this core's clock (the runner's now_s). Without localization
        (`localization.enabled: false`) fixes are dropped here.
        """
        if self.params.localization is not None:
            if len(self._fixes) == MAX_QUEUED_FIXES:  # the append below drops the oldest
                self._fixes_overflowed += 1
            self._fixes.append(fix)

    def localization_status(self) -> LocalizationStatus | None:
        """The latest cycle's localization figures (None without localization or before a cycle)."""
        sample = self._latest
        return None if sample is None else sample.localization

    def calibration(self) -> dict[str, Any]:
        """Configured and estimated geometry with sigmas (`cmd/calibration`); CommandError without localization."""
        params = self.params.localization
        if params is None:
            raise CommandError("calibration: localization is not enabled (localization.enabled: false)")
        return calibration_reply(self.localization_status(), self.geometry, params)

    def validate_trajectory(self, spec: Mapping[str, Any]) -> TrajectorySource:
        """Parse (and where possible build) a trajectory on the caller's thread, not the loop's."""
        try:
            parsed = parse_trajectory(spec, max_speed_m_s=self.params.linear_speed_limit_m_s,
                                      max_angular_speed_rad_s=self.params.angular_speed_limit_rad_s,
                                      max_accel_m_s2=self.params.linear_accel_limit_m_s2)
            if isinstance(parsed, WaypointsSpec):
                # Up to 10,000 points: build here (the start speed is applied in O(1) at start).
                # Absolute points need only the heading, to pick the branch of each segment's
                # heading nearest the robot's (stable over one cycle).
                return PrebuiltWaypoints(parsed, self.machine.odometry.theta_rad, self.machine.motion)
            return parsed
        except TrajectoryError as exc:
            raise CommandError(f"trajectory: {exc}") from None

    def set_cmd_vel(self, v_m_s: float, omega_rad_s: float) -> CommandFuture:
        """Validate a teleop setpoint (here, on the caller's thread) and queue it, stamped on arrival."""
        if not (math.isfinite(v_m_s) and math.isfinite(omega_rad_s)):
            raise CommandError("cmd_vel: v_m_s and omega_rad_s must be finite numbers")
        if abs(v_m_s) > self.params.linear_speed_limit_m_s:
            raise CommandError(f"cmd_vel: |v_m_s| {v_m_s} exceeds limit {self.params.linear_speed_limit_m_s}")
        if abs(omega_rad_s) > self.params.angular_speed_limit_rad_s:
            raise CommandError(
                f"cmd_vel: |omega_rad_s| {omega_rad_s} exceeds limit {self.params.angular_speed_limit_rad_s}"
            )
        if self.state in (State.FAULT, State.ESTOP, State.STARTING, State.STOPPING):
            raise CommandError(f"cmd_vel: {self.machine.not_armed_reason()}")
        return self.submit(CmdVel(v_m_s, omega_rad_s, self._clock()))

    def request_shutdown(self) -> None:
        """Ask the next cycle to send zero and IDLE to both drives and stop."""
        self._shutdown.set()

    @property
    def shutdown_requested(self) -> bool:
        return self._shutdown.is_set()

    def emergency_stop_from_other_thread(self, now_s: float) -> None:
        """Last resort when the control thread is hung at shutdown: zero and IDLE from the caller's thread."""
        for action in (DriveAction.FORGET_COMMANDS, DriveAction.ZERO, DriveAction.DISABLE):
            self._stop_call(action, now_s)
        for port in self.ports:
            port.end_cycle(now_s)

    def latest_sample(self) -> CycleSample | None:
        return self._latest

    def trajectory_progress(self) -> tuple[str, float] | None:
        """(kind, progress 0..1) of the trajectory being tracked, or None."""
        return self.machine.trajectory_progress()

    def status(self) -> StatusSnapshot:
        progress = self.trajectory_progress()
        trajectory = None if progress is None else {"kind": progress[0], "progress": progress[1]}
        summary = self.stats.summary()
        drives: dict[str, dict[str, Any]] = {}
        for name, drive in (("right", self.right), ("left", self.left)):
            st = drive.status()
            drives[name] = {"state": st.state, "error": st.error_code, "error_text": st.error_text,
                            "armed": st.armed, "info": st.info, "rebooted": st.rebooted}
        counters = dict(self.counters)
        counters["overruns"] = self.stats.overruns
        if self._fixes_overflowed:
            counters["dropped_fixes"] = counters.get("dropped_fixes", 0) + self._fixes_overflowed
        links: list[dict[str, Any]] = []
        for port in self.ports:
            for key, value in port.counters().items():
                counters[key] = counters.get(key, 0) + value
            link = port.link_status()
            links.append({"name": link.name, "state": link.state, "error": link.error, "losses": link.losses,
                          "reconnects": link.reconnects, "bus_offs": link.bus_offs})
        worst = next((s for s in ("lost", "reconnecting") if any(li["state"] == s for li in links)), "connected")
        loc = self.localization_status()
        loc_params = self.params.localization
        return StatusSnapshot(
            localization=None if loc is None or loc_params is None else status_dict(loc, self.geometry, loc_params),
            state=self.state.value,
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
            link=worst,
            links=links,
        )

    def running_config(self) -> dict[str, Any]:
        return dict(self._running_config)

    def hold_still(self) -> Trajectory:
        return hold_at(self.machine.pose)


def _resolve(fut: CommandFuture, outcome: dict[str, Any] | BaseException) -> None:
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

