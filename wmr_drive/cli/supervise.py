"""The main thread of `run` while the control loop runs: READY, STATUS=, state changes, console lines.

Also where the localization's trouble is logged (runtime/localization_log.py): the control thread
only publishes its per-cycle status; this thread, about once a second, reads the latest one and
logs what changed. Moved out of cli/app.py (the composition root) to keep each module to one job.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from wmr_drive.runtime.control import ControlCore
from wmr_drive.runtime.localization_log import LocalizationReporter
from wmr_drive.runtime.process import ProcessGuard
from wmr_drive.runtime.runners import RealtimeRunner

__all__ = ["loop_health", "status_line", "stop_in_time", "supervise"]

log = logging.getLogger("wmr_drive")

_SUPERVISE_MAX_SLEEP_S = 1.0  # the main thread's longest sleep while the loop runs [s]


def status_line(core: ControlCore) -> str:
    """One line for sd_notify STATUS= and the console (cheap: no statistics)."""
    parts: list[str] = [core.state]
    progress = core.trajectory_progress()
    if progress is not None:
        parts.append(f"{progress[0]} {100.0 * progress[1]:.0f}%")
    s = core.latest_sample()
    if s is not None:
        parts.append(f"x={s.x_m:+.3f} m y={s.y_m:+.3f} m theta={s.theta_rad:+.3f} rad")
        if progress is not None:
            parts.append(f"along={s.along_track_m * 1e3:+.1f} mm cross={s.cross_track_m * 1e3:+.1f} mm")
    if core.fault:
        parts.append(f"fault: {core.fault}")
    return ", ".join(parts)


def loop_health(core: ControlCore) -> Callable[[], bool]:
    """True while the loop has cycled since the last call and mostly met its deadlines."""
    last = [core.stats.cycles, core.stats.overruns]

    def healthy() -> bool:
        cycles, overruns = core.stats.cycles, core.stats.overruns
        ran, missed = cycles - last[0], overruns - last[1]
        last[0], last[1] = cycles, overruns
        return ran > 0 and missed <= ran // 2 and not core.stopped.is_set()

    return healthy


def stop_in_time(core: ControlCore, runner: RealtimeRunner, guard: ProcessGuard, stop_timeout_s: float) -> None:
    """Zero and IDLE on both drives within stop_timeout_s of the stop request (the signal or the
    crash), from the control thread or, if it does not manage, from this one."""
    core.request_shutdown()
    t0 = guard.stop_requested_s if guard.stop_requested_s is not None else time.monotonic()
    left_s = max(0.0, stop_timeout_s - (time.monotonic() - t0))
    if not runner.finished.is_set() and not core.stopped.wait(left_s):
        log.error("control loop did not stop in %.2f s: sending zero and IDLE from the main thread", stop_timeout_s)
        core.emergency_stop_from_other_thread(time.monotonic())
    runner.join(1.0)


def supervise(core: ControlCore, runner: RealtimeRunner, notifier: Any, feeder: Any,
              guard: ProcessGuard, console_period_s: float) -> None:
    """The main thread while the loop runs: READY, STATUS=, state-change, localization and console
    log lines.

    It sleeps until something happens (a state change, the stop request, the control thread's
    end) or the next console line is due, instead of waking ten times a second to look; it looks
    at least every _SUPERVISE_MAX_SLEEP_S, and so at the localization's status.
    """
    reporter = LocalizationReporter() if core.params.localization is not None else None
    wake = threading.Event()
    core.state_changed.follow(wake)
    runner.finished.follow(wake)
    guard.on_stop(wake.set)
    stop = guard.stop
    ready_sent = False
    last_state = core.state
    next_console = time.monotonic()
    while True:
        # A stop event set directly (run_daemon's stop_event) runs no callback: looked at at least
        # every _SUPERVISE_MAX_SLEEP_S.
        now = time.monotonic()
        sleep_s = _SUPERVISE_MAX_SLEEP_S if console_period_s <= 0 else max(0.0, next_console - now)
        wake.wait(min(sleep_s, _SUPERVISE_MAX_SLEEP_S))
        wake.clear()  # before reading the state: a change from now on wakes the next wait
        if stop.is_set() or runner.finished.is_set():
            if reporter is not None:  # what the rate limit still held
                reporter.report(core.localization_status(), time.monotonic(), flush=True)
            return
        state = core.state  # read once per pass: READY=1 always precedes the first armed STATUS=
        # READY once start-up is over: drives armed, or deliberately e-stopped by an operator
        # (the daemon then waits for reset; systemd must not time it out and restart it armed).
        if not ready_sent and state in ("IDLE", "TRACKING", "TELEOP", "ESTOP"):
            ready_sent = True
            notifier.ready()
            feeder.start()
            log.info("drives armed: READY")
        changed = state != last_state
        if changed:
            last_state = state
            if state in ("FAULT", "ESTOP"):
                log.error("state %s: %s", state, core.fault)
            else:
                log.info("state %s", state)
        now = time.monotonic()
        if reporter is not None:
            reporter.report(core.localization_status(), now)
        if changed or now >= next_console:
            line = status_line(core)
            notifier.status(line)
            if now >= next_console and console_period_s > 0:
                log.info("%s", line)
                next_console = now + console_period_s
