"""The build-and-run layer behind the CLI: config -> buses, drivers, simulator, core -> run.

This is the only module (with cli.py) that knows the config; it hands plain values to the
core, the drivers and the simulator.
"""

from __future__ import annotations

import logging
import math
import os
import sys
import threading
import time
from collections.abc import Callable, Mapping
from contextlib import ExitStack
from typing import Any

from wmr_drive.backends import LockstepRobot, SimLink, backend_for
from wmr_drive.cli import localization_setup as loc_setup
from wmr_drive.cli.csv_log import CSV_COLUMNS as CSV_COLUMNS  # the log's header, for the CLI's users
from wmr_drive.cli.csv_log import CsvLog
from wmr_drive.cli.sim_fixes import LockstepFixFeed, start_fix_publisher, zenoh_fix_publishing
from wmr_drive.cli.supervise import loop_health, stop_in_time, supervise
from wmr_drive.config import Config, ConfigError, to_builtins
from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.core.localization import Prior
from wmr_drive.core.state_machine_types import StartTrajectory
from wmr_drive.runtime.api import CommandError
from wmr_drive.runtime.control import ControlCore, CoreParams
from wmr_drive.runtime.process import EXIT_CRASH, ProcessGuard, install_test_hooks
from wmr_drive.runtime.runners import RealtimeRunner, run_lockstep

log = logging.getLogger("wmr_drive")

# ---------------------------------------------------------------------------- building blocks
def geometry_from(cfg: Config) -> DiffDriveGeometry:
    r = cfg.robot
    return DiffDriveGeometry(
        wheel_radius_m=r.wheel_radius_m,
        track_half_width_m=r.track_half_width_m,
        right_radius_multiplier=r.right_radius_multiplier,
        left_radius_multiplier=r.left_radius_multiplier,
    )


def controller_gains_from(cfg: Config) -> dict[str, float]:
    """The configured gains the chosen controller uses; others are reported, not silently dropped."""
    from wmr_drive.core.controllers import DEFAULT_GAINS

    used = DEFAULT_GAINS[cfg.control.controller]
    gains = cfg.control.gains.as_dict()
    unused = sorted(set(gains) - set(used))
    if unused:
        log.warning("control.gains: %s not used by controller %s (it uses %s); ignored",
                    ", ".join(unused), cfg.control.controller, ", ".join(used))
    return {k: v for k, v in gains.items() if k in used}


def core_params_from(cfg: Config, localization_prior: Prior | None = None) -> CoreParams:
    """localization_prior: the saved calibration (default: the configured geometry) when localization is on."""
    c, lim, s = cfg.control, cfg.limits, cfg.safety
    start_pose = cfg.sim.start_pose if cfg.sim is not None else (0.0, 0.0, 0.0)
    return CoreParams(
        rate_hz=c.rate_hz,
        controller=c.controller,
        gains=controller_gains_from(cfg),
        feedforward=c.feedforward,
        compensator=c.compensator,
        wheel_speed_limit_rad_s=lim.wheel_speed_rad_s,
        wheel_accel_limit_rad_s2=lim.wheel_accel_rad_s2,
        linear_speed_limit_m_s=lim.linear_speed_m_s,
        angular_speed_limit_rad_s=lim.angular_speed_rad_s,
        linear_accel_limit_m_s2=lim.linear_accel_m_s2,
        feedback_timeout_s=s.feedback_timeout_s,
        heartbeat_timeout_s=s.heartbeat_timeout_s,
        cmd_vel_timeout_s=s.cmd_vel_timeout_s,
        arm_timeout_s=s.arm_timeout_s,
        loop_stall_timeout_s=s.loop_stall_timeout_s,
        start_pose=tuple(start_pose),  # type: ignore[arg-type]
        localization=loc_setup.localization_params_from(cfg, localization_prior),
    )


_SECRET_WORDS = ("password", "secret", "private_key", "token")


def redacted(value: Any) -> Any:
    """The config as plain data with secrets (Zenoh passwords, key files) replaced by "***"."""
    if isinstance(value, dict):
        return {k: "***" if any(w in str(k).lower() for w in _SECRET_WORDS) else redacted(v)
                for k, v in value.items()}
    if isinstance(value, list):
        return [redacted(v) for v in value]
    return value


class Daemon:
    """A built daemon: the drives and links of the configured backend, and the control core."""

    def __init__(self, cfg: Config, *, sim_link: SimLink | None = None, can_log: str | None = None,
                 clock: Callable[[], float] = time.monotonic, localization_prior: Prior | None = None) -> None:
        """sim_link: reach a simulated robot (LockstepSim.link, EmbeddedSim.link) instead of the configured drives."""
        self.cfg = cfg
        self.hardware = backend_for(cfg).build_hardware(sim_link=sim_link, can_log=can_log, clock=clock)
        hw = self.hardware
        try:
            self.core = ControlCore(
                core_params_from(cfg, localization_prior), geometry_from(cfg), hw.right, hw.left, hw.ports,
                clock=clock, running_config=redacted(to_builtins(cfg)),
            )
        except BaseException:
            hw.close()
            raise

    def close(self) -> None:
        self.hardware.close()


# ---------------------------------------------------------------------------- simulate (lock-step)
class LockstepClock:
    """Simulated time shared by the core (command stamps) and the simulated robot."""

    def __init__(self) -> None:
        self.t_s = 0.0

    def __call__(self) -> float:
        return self.t_s


def simulate(
    cfg: Config,
    trajectory: Mapping[str, Any],
    duration_s: float,
    *,
    log_path: str | None = None,
    can_log: str | None = None,
    on_cycle: Callable[[float, ControlCore, LockstepRobot], None] | None = None,
    channel: str | None = None,
    state_file: str | None = None,
) -> dict[str, Any]:
    """Run the full daemon stack against the simulated robot in lock-step; return a summary.

    state_file: with localization on, start from the calibration saved there and save it at the
    end (without it simulate neither reads nor writes one, so runs stay reproducible).

    on_cycle(t_s, core, robot) runs after every cycle with the backend's simulated robot (tests
    inject faults and commands there);
    channel names the in-process virtual CAN channel (default: a unique one), so a test can
    put a third node on the same bus.
    """
    clock = LockstepClock()
    backend = backend_for(cfg)
    with ExitStack() as stack:
        sim = stack.enter_context(backend.lockstep_sim(channel=channel))
        robot = sim.robot
        state_path, prior = loc_setup.simulation_state(cfg, state_file)  # (None, None) unless --state-file
        daemon = Daemon(cfg, sim_link=sim.link, can_log=can_log, clock=clock, localization_prior=prior)
        stack.callback(daemon.close)
        core = daemon.core
        loc_on = core.params.localization is not None
        try:
            core.submit(StartTrajectory(core.validate_trajectory(trajectory)))
        except CommandError as exc:
            raise ConfigError(f"--trajectory: {exc}") from None

        writer = mcap_log = None
        if log_path and log_path.lower().endswith(".mcap"):
            from wmr_drive.cli.telemetry_build import open_simulation_log

            mcap_log = open_simulation_log(log_path, cfg, core, stack)
        elif log_path:
            extra = (loc_setup.LOCALIZATION_CSV_COLUMNS, loc_setup.csv_extra) if loc_on else None
            writer = CsvLog(stack.enter_context(open(log_path, "w", newline="", encoding="utf-8")), extra)
            stack.callback(writer.flush)  # after the loop, however it ends; before the file closes

        fixes = LockstepFixFeed(robot, core)  # sim.pose_fixes: into the fix queue, as a real source's

        def advance(t_s: float) -> None:
            clock.t_s = t_s
            robot.advance_to(t_s)
            fixes.deliver()

        def after_cycle(t_s: float) -> None:
            s = core.latest_sample()
            tx, ty, tth = robot.truth_pose
            if writer is not None and s is not None:
                writer.add(t_s, s, (tx, ty, tth))
            if mcap_log is not None and s is not None:
                mcap_log.write_cycle(t_s, s, (tx, ty, tth))
            if on_cycle is not None:
                on_cycle(t_s, core, robot)

        wall0 = time.perf_counter()
        wanted = writer is not None or mcap_log is not None or on_cycle is not None  # else skip the truth read
        cycles = run_lockstep(core, advance, duration_s, after_cycle if wanted else None)
        wall_s = time.perf_counter() - wall0
        s = core.latest_sample()
        tx, ty, tth = robot.truth_pose
        summary: dict[str, Any] = {
            "cycles": cycles,
            "robot_time_s": round(cycles * core.period_s, 4),
            "wall_time_s": round(wall_s, 3),
            "real_time_factor": round(cycles * core.period_s / wall_s, 1) if wall_s > 0 else math.inf,
            "state": core.state,
            "fault": core.fault,
            "startup_failure": core.startup_failure,
        }
        if s is not None:
            summary.update(
                x_m=round(s.x_m, 6), y_m=round(s.y_m, 6), theta_rad=round(s.theta_rad, 6),
                true_x_m=round(tx, 6), true_y_m=round(ty, 6), true_theta_rad=round(tth, 6),
                odometry_vs_truth_m=round(math.hypot(s.x_m - tx, s.y_m - ty), 6),
                along_track_m=round(s.along_track_m, 6), cross_track_m=round(s.cross_track_m, 6),
            )
        summary["counters"] = core.status().counters
        summary.update(loc_setup.finish_simulation(cfg, core, state_path))  # estimates; saved with --state-file
        return summary


# ---------------------------------------------------------------------------- run (real time)
def _own_command() -> str:
    """How the user ran this program (`.venv/bin/wmr-drive` under make), for hints they can paste."""
    argv0 = sys.argv[0] if sys.argv else ""
    if os.path.basename(argv0) == "wmr-drive":
        return os.path.relpath(argv0) if not os.path.isabs(argv0) or argv0.startswith(os.getcwd()) else argv0
    return "wmr-drive"


def start_telemetry(cfg: Config, core: ControlCore, stack: ExitStack,
                    sim_fixes: Callable[[], list[Any]] | None = None) -> tuple[str, Any]:
    from wmr_drive.runtime.commands import CoreCommands
    from wmr_drive.telemetry.server import TelemetryServer
    from wmr_drive.telemetry.session import DAEMON_DEFAULTS, close_session, open_session

    t = cfg.telemetry
    try:
        session = open_session(None if t.zenoh_config_file else t.zenoh, t.zenoh_config_file, defaults=DAEMON_DEFAULTS)
    except Exception as exc:  # zenoh raises its own ZError for bad configs and busy ports
        raise ConfigError(f"telemetry.zenoh: cannot open the Zenoh session: {exc}") from None
    stack.callback(close_session, session)
    prefix = t.prefix(cfg.robot.id)
    from wmr_drive.cli.telemetry_build import ros2_settings_from, start_foxglove
    commands = CoreCommands(core)
    try:
        server = TelemetryServer(commands, session, prefix, t.rate_hz, t.status_rate_hz, ros2=ros2_settings_from(t),
                                 on_control_thread=t.publish_on_control_thread)
    except ValueError as exc:
        raise ConfigError(f"telemetry.ros2: {exc}") from None
    server.start()
    stack.callback(server.stop)
    start_foxglove(cfg, commands, stack)
    start_fix_publisher(session, prefix, sim_fixes, stack)  # the embedded simulator's sim.pose_fixes
    return prefix, server  # the key prefix, and the TelemetryServer (its counters)


def run_daemon(
    cfg: Config,
    *,
    trajectory: Mapping[str, Any] | None = None,
    can_log: str | None = None,
    telemetry: bool = True,
    config_path: str = "",
    stop_event: threading.Event | None = None,
    console_period_s: float = 1.0,
) -> int:
    """The daemon in real time until a stop signal, a crash or stop_event; returns the exit code.

    Every ending takes the same path (wmr_drive.runtime.process): zero and IDLE on both drives
    within safety.stop_timeout_s of the request, then exit 0 for a stop signal or stop_event,
    EXIT_CRASH (4) after an unhandled exception in any thread (logged with its traceback).
    """
    stop = stop_event or threading.Event()
    # Outermost: it also covers the teardown. Without stop_event this is the CLI: the process ends.
    with ProcessGuard(stop, ignore_sigpipe=True, process_ends=stop_event is None) as guard:
        code = _run_guarded(cfg, guard, trajectory, can_log, telemetry and cfg.telemetry.enabled, console_period_s)
        if code == 0 and guard.crash is not None:  # a thread died during the teardown
            log.error("unhandled %s in thread %s while shutting down; exit %d",
                      type(guard.crash).__name__, guard.crash_thread, EXIT_CRASH)
            return EXIT_CRASH
    return code


def _run_guarded(cfg: Config, guard: ProcessGuard, trajectory: Mapping[str, Any] | None, can_log: str | None,
                 telemetry: bool, console_period_s: float) -> int:
    from wmr_drive.runtime.notify import Notifier, WatchdogFeeder
    from wmr_drive.runtime.realtime import apply_realtime

    # Other threads (telemetry, embedded simulator) hold the GIL for at most this long before the
    # control thread, woken at its deadline, gets it: 1 ms instead of CPython's default 5 ms.
    sys.setswitchinterval(0.001)
    notifier = Notifier()
    with ExitStack() as stack:
        stack.callback(notifier.close)
        backend = backend_for(cfg)
        embedded = stack.enter_context(backend.embedded_sim())
        if embedded is not None:
            log.info("simulated robot running in this process")
        daemon = Daemon(cfg, sim_link=embedded.link if embedded is not None else None, can_log=can_log,
                        localization_prior=loc_setup.run_prior(cfg))
        stack.callback(daemon.close)
        core = daemon.core
        loc_setup.start_saver(cfg, core, stack)  # the state file: every save_period_s and after the stop
        loc_setup.warn_without_fix_input(cfg, telemetry)
        if trajectory is not None:
            try:
                core.submit(StartTrajectory(core.validate_trajectory(trajectory)))
            except CommandError as exc:
                raise ConfigError(f"--trajectory: {exc}") from None

        def on_control_thread_start() -> None:
            if cfg.control.realtime:
                warning = apply_realtime(cfg.control.realtime_priority)
                if warning:
                    log.warning("control.realtime: %s; running without realtime priority", warning)

        runner = RealtimeRunner(core, on_start=on_control_thread_start,
                                before_cycle=embedded.step if embedded is not None else None)
        # First: the next cycle sends zero and IDLE, without waiting for the main thread.
        guard.on_stop(core.request_shutdown)

        def stall() -> None:  # test hook: the next cycle blocks 3 s (proves the watchdogs stop)
            runner.stall_s = 3.0

        install_test_hooks(guard, stall)
        if telemetry:
            prefix, _ = start_telemetry(cfg, core, stack, embedded.take_fixes if embedded is not None else None)
            endpoints = cfg.telemetry.zenoh.get("listen/endpoints", [])
            hint = f" --connect {endpoints[0]}" if endpoints and not cfg.telemetry.zenoh_config_file else ""
            log.info("telemetry on Zenoh under %s/**; watch it from another terminal with: "
                     "%s monitor%s --robot %s", prefix, _own_command(), hint, cfg.robot.id)
        runner.start()
        log.info("control loop running at %.0f Hz, controller %s", core.params.rate_hz, core.params.controller)
        feeder = WatchdogFeeder(notifier, loop_health(core))
        try:
            supervise(core, runner, notifier, feeder, guard, console_period_s)
        except BaseException as exc:  # the main thread itself crashed: the same stop, exit 4
            guard.report_crash(exc)
        finally:
            # Whatever ended the main loop (a signal, a crash, stop_event): the drives stop.
            notifier.stopping()
            stop_in_time(core, runner, guard, cfg.safety.stop_timeout_s)
            feeder.stop()
        if core.startup_failure is not None:
            notifier.status(f"start-up failed: {core.startup_failure}")
            log.error("start-up failed: %s", core.startup_failure)
            return 3
        crash, thread = (guard.crash, guard.crash_thread) if guard.crash is not None else (runner.error, "wmr-control")
        if crash is not None:  # the traceback is in the log already (ProcessGuard.report_crash)
            notifier.status(f"stopped after a crash in thread {thread}: {crash!r}")
            log.error("stopped after an unhandled %s in thread %s: zero velocity sent and both drives "
                      "disabled; exit %d", type(crash).__name__, thread, EXIT_CRASH)
            return EXIT_CRASH
        log.info("stopped: zero velocity sent and both drives disabled")
    return 0


def run_sim_server(cfg: Config, stop: threading.Event) -> int:
    """`wmr-drive sim`: the simulated robot in real time, reachable from other processes."""
    return backend_for(cfg).serve_sim(stop, zenoh_fix_publishing(cfg))
