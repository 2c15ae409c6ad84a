"""`calibrate umbmark --live`: the UMBmark runs on the robot itself, in real time, the operator measuring.

Each run builds the daemon from the config with that run's odometry parameters (the drives of
the config, or the embedded simulator of a `sim` section on a virtual bus), arms the drives,
drives the run's trajectory on odometry (localization off: UMBmark measures odometry) with the
control loop on its own thread, waits until the robot has stopped, and disarms. Before each
run the operator puts the robot on the mark, heading +x, and confirms; the daemon's odometry
starts at the origin. The drives are zeroed and disabled on every ending, Ctrl-C included.
The daemon must not be running meanwhile (it owns the bus): stop the service first.

`RealtimeDaemon` is that daemon in real time (also `calibrate fixes --live`'s,
tools/calibrate/fixes_live.py): built from the config, its control loop on its own thread, and
stopped safely (zero and IDLE on both drives) whenever its `with` block ends.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from concurrent.futures import Future
from contextlib import ExitStack
from types import TracebackType
from typing import Any

import msgspec

from wmr_drive.backends import backend_for
from wmr_drive.cli.app import Daemon, start_telemetry
from wmr_drive.config import Config
from wmr_drive.core.samples import CycleSample
from wmr_drive.runtime.control import ControlCore
from wmr_drive.runtime.runners import RealtimeRunner
from wmr_drive.tools.calibrate.runs import InputEnded, with_odometry
from wmr_drive.tools.calibrate.umbmark import RunEnd
from wmr_drive.tools.calibrate.umbmark_formulas import Odometry
from wmr_drive.tools.lockstep import start_trajectory


class RunAborted(RuntimeError):
    """A real-time run ended before its end (the drives, the daemon, the fixes): the robot was stopped."""


class RealtimeDaemon:
    """The config's daemon with its control loop on a thread; a context manager that always stops it.

    telemetry: also serve Zenoh as `run` does (the `<prefix>/fix` subscriber with localization on;
    the embedded simulator's sim.pose_fixes published there). The loop starts with `start()`;
    leaving the `with` block (done, an error, Ctrl-C) sends zero and IDLE from the control thread
    or, if it does not manage within stop_timeout_s, from the caller's, then closes everything.
    """

    def __init__(self, cfg: Config, *, telemetry: bool = False, stop_timeout_s: float = 2.0) -> None:
        self._stack = ExitStack()
        self._stop_timeout_s = stop_timeout_s
        self.prefix: str | None = None
        self.telemetry: Any = None  # the TelemetryServer with telemetry
        try:
            embedded = self._stack.enter_context(backend_for(cfg).embedded_sim())
            daemon = Daemon(cfg, sim_link=embedded.link if embedded is not None else None)
            self._stack.callback(daemon.close)
            self.core: ControlCore = daemon.core
            self.runner = RealtimeRunner(self.core, before_cycle=embedded.step if embedded is not None else None)
            if telemetry:
                self.prefix, self.telemetry = start_telemetry(
                    cfg, self.core, self._stack, embedded.take_fixes if embedded is not None else None)
        except BaseException:
            self._stack.close()
            raise
        self._started = False
        self._started_trajectory: Future[dict[str, Any]] | None = None  # resolved once the loop took it

    def __enter__(self) -> RealtimeDaemon:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def start(self) -> None:
        self._started = True
        self.runner.start()

    def close(self) -> None:
        """Zero and IDLE on both drives (whatever happened), then the telemetry, drives and simulator."""
        try:
            if self._started:
                core = self.core
                core.request_shutdown()  # zero and IDLE at the next cycle
                if not self.runner.finished.is_set() and not core.stopped.wait(self._stop_timeout_s):
                    core.emergency_stop_from_other_thread(time.monotonic())
                self.runner.join(self._stop_timeout_s)
        finally:
            self._stack.close()

    @property
    def sample(self) -> CycleSample | None:
        return self.core.latest_sample()

    def start_trajectory(self, trajectory: Mapping[str, Any]) -> None:
        """Queue a trajectory (validated here); it starts at the next cycle once the drives are armed."""
        self._started_trajectory = start_trajectory(self.core, trajectory)

    def check(self, label: str) -> None:
        """RunAborted when the loop has ended, the drives did not arm or the daemon faulted."""
        core = self.core
        if self.runner.finished.is_set() or core.startup_failure is not None:
            raise RunAborted(f"{label}: the drives did not arm or the loop stopped: {core.startup_failure}")
        if core.fault is not None:
            raise RunAborted(f"{label}: the daemon faulted: {core.fault}")

    def wait_trajectory(self, label: str, *, settle_s: float, timeout_s: float,
                        watch: Callable[[], None] | None = None, poll_s: float = 0.05) -> None:
        """Until the trajectory has ended and settle_s [s] more have passed; watch() may raise to abort."""
        deadline = time.monotonic() + timeout_s
        ended_at = math.inf
        while time.monotonic() < deadline:
            self.check(label)
            if watch is not None:
                watch()
            progress = self.core.trajectory_progress() if self._trajectory_taken(label) else None
            now = time.monotonic()
            if ended_at == math.inf and progress is not None and progress[1] >= 1.0:
                ended_at = now
            if now >= ended_at + settle_s:
                return
            time.sleep(poll_s)
        raise RunAborted(f"{label}: the run did not end within {timeout_s:g} s")

    def _trajectory_taken(self, label: str) -> bool:
        """True once the control thread runs the trajectory started last (until then the progress
        is the previous one's, ended); RunAborted when it refused it."""
        fut = self._started_trajectory
        if fut is None or not fut.done():
            return False
        if fut.exception() is not None:
            raise RunAborted(f"{label}: the trajectory was refused: {fut.exception()}")
        return True


class LiveRunner:
    """Drives each run in real time; `ready(label)` returns once the robot is on the mark."""

    def __init__(self, cfg: Config, ready: Callable[[str], object], *, settle_s: float = 1.0,
                 timeout_s: float = 600.0) -> None:
        self._cfg = msgspec.structs.replace(
            cfg, localization=msgspec.structs.replace(cfg.localization, enabled=False),
            sim=None if cfg.sim is None else msgspec.structs.replace(cfg.sim, start_pose=(0.0, 0.0, 0.0)))
        self._ready = ready
        self._settle_s = settle_s
        self._timeout_s = timeout_s
        self.runs = 0

    def drive(self, trajectory: Mapping[str, Any], odometry: Odometry, label: str) -> RunEnd:
        self._ready(label)
        self.runs += 1
        with RealtimeDaemon(with_odometry(self._cfg, odometry)) as daemon:
            daemon.start_trajectory(trajectory)
            daemon.start()
            daemon.wait_trajectory(label, settle_s=self._settle_s, timeout_s=self._timeout_s)
            sample = daemon.sample
            assert sample is not None
            return RunEnd(odometry=(sample.x_m, sample.y_m))


def press_enter(label: str, ask: Callable[[str], str] = input) -> None:
    """The operator puts the robot on the mark; InputEnded when stdin ends first (the run never starts)."""
    try:
        ask(f"{label}: put the robot on the mark, heading +x, then press Enter ")
    except EOFError:
        raise InputEnded(f"the input ended (EOF) before the robot was confirmed on the mark for {label}") from None
