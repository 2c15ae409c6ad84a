"""`calibrate umbmark --live`: the UMBmark runs on the robot itself, in real time, the operator measuring.

Each run builds the daemon from the config with that run's odometry parameters (the drives of
the config, or the embedded simulator of a `sim` section on a virtual bus), arms the drives,
drives the run's trajectory on odometry (localization off: UMBmark measures odometry) with the
control loop on its own thread, waits until the robot has stopped, and disarms. Before each
run the operator puts the robot on the mark, heading +x, and confirms; the daemon's odometry
starts at the origin. The drives are zeroed and disabled on every ending, Ctrl-C included.
The daemon must not be running meanwhile (it owns the bus): stop the service first.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from contextlib import ExitStack
from typing import Any

import msgspec

from wmr_drive.backends import backend_for
from wmr_drive.cli.app import Daemon
from wmr_drive.config import Config, ConfigError
from wmr_drive.core.state_machine_types import StartTrajectory
from wmr_drive.runtime.api import CommandError
from wmr_drive.runtime.runners import RealtimeRunner
from wmr_drive.tools.calibrate_runs import with_odometry
from wmr_drive.tools.calibrate_umbmark import RunEnd
from wmr_drive.tools.umbmark import Odometry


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
        cfg = with_odometry(self._cfg, odometry)
        self.runs += 1
        with ExitStack() as stack:
            embedded = stack.enter_context(backend_for(cfg).embedded_sim())
            daemon = Daemon(cfg, sim_link=embedded.link if embedded is not None else None)
            stack.callback(daemon.close)
            core = daemon.core
            runner = RealtimeRunner(core, before_cycle=embedded.step if embedded is not None else None)
            try:
                core.submit(StartTrajectory(core.validate_trajectory(trajectory)))
            except CommandError as exc:
                raise ConfigError(f"trajectory: {exc}") from None
            runner.start()
            try:
                self._wait_done(core, runner, label)
                sample = core.latest_sample()
                assert sample is not None
                return RunEnd(odometry=(sample.x_m, sample.y_m))
            finally:
                core.request_shutdown()  # zero and IDLE at the next cycle, whatever happened
                if not core.stopped.wait(2.0):
                    core.emergency_stop_from_other_thread(time.monotonic())
                runner.join(2.0)
        raise AssertionError("unreachable")

    def _wait_done(self, core: Any, runner: RealtimeRunner, label: str) -> None:
        deadline = time.monotonic() + self._timeout_s
        ended_at = math.inf
        while time.monotonic() < deadline:
            if runner.finished.is_set() or core.startup_failure is not None:
                raise RuntimeError(f"{label}: the drives did not arm or the loop stopped: {core.startup_failure}")
            if core.fault is not None:
                raise RuntimeError(f"{label}: the daemon faulted: {core.fault}")
            progress = core.trajectory_progress()
            now = time.monotonic()
            if ended_at == math.inf and progress is not None and progress[1] >= 1.0:
                ended_at = now
            if now >= ended_at + self._settle_s:
                return
            time.sleep(0.05)
        raise RuntimeError(f"{label}: the run did not end within {self._timeout_s:g} s")


def press_enter(label: str, ask: Callable[[str], str] = input) -> None:
    """The operator puts the robot on the mark."""
    ask(f"{label}: put the robot on the mark, heading +x, then press Enter ")
