"""The daemon stack against the simulated robot in lock-step, advanced cycle by cycle under a tool's control.

What `wmr-drive simulate` does (wmr_drive.cli.app.simulate), but open-ended: a calibration or a
benchmark starts trajectories, runs until a condition, reads the ground truth and the daemon's
state between cycles. The same building blocks: the backend's lock-step robot, the Daemon built
from the config, one cycle per period on simulated time; fixes of the simulated pose reference
(sim.pose_fixes) go through the same ingestion path as in `simulate` (wmr_drive.cli.sim_fixes).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from concurrent.futures import Future
from contextlib import ExitStack
from types import TracebackType
from typing import Any

from wmr_drive.backends import backend_for
from wmr_drive.cli.app import Daemon, LockstepClock
from wmr_drive.cli.sim_fixes import LockstepFixFeed
from wmr_drive.config import Config, ConfigError
from wmr_drive.core.samples import CycleSample
from wmr_drive.core.state_machine_types import StartTrajectory
from wmr_drive.runtime.api import CommandError
from wmr_drive.runtime.control import ControlCore

Pose = tuple[float, float, float]


def start_trajectory(core: ControlCore, trajectory: Mapping[str, Any]) -> Future[dict[str, Any]]:
    """Queue a trajectory on `core` (validated here, ConfigError when invalid); it starts at the
    next cycle once the drives are armed; the future resolves when the control thread took it."""
    try:
        return core.submit(StartTrajectory(core.validate_trajectory(trajectory)))
    except CommandError as exc:
        raise ConfigError(f"trajectory: {exc}") from None


class LockstepSession:
    """One simulated robot and one daemon, stepped by the caller; a context manager (closes both)."""

    def __init__(self, cfg: Config) -> None:
        self.cfg = cfg
        self._stack = ExitStack()
        try:
            sim = self._stack.enter_context(backend_for(cfg).lockstep_sim())
            self.robot = sim.robot
            self.clock = LockstepClock()
            daemon = Daemon(cfg, sim_link=sim.link, clock=self.clock)
            self._stack.callback(daemon.close)
            self.core = daemon.core
            self.fixes = LockstepFixFeed(self.robot, self.core)
        except BaseException:
            self._stack.close()
            raise
        self.period_s = self.core.period_s
        self._k = 0

    def __enter__(self) -> LockstepSession:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        self._stack.close()

    @property
    def t_s(self) -> float:
        """Simulated time of the last cycle [s] (-period before the first)."""
        return (self._k - 1) * self.period_s

    @property
    def truth(self) -> Pose:
        """The robot's true pose (x_m, y_m, theta_rad) now."""
        return self.robot.truth_pose

    @property
    def sample(self) -> CycleSample | None:
        return self.core.latest_sample()

    def start(self, trajectory: Mapping[str, Any]) -> None:
        """Queue a trajectory (validated here); it starts at the next cycle once the drives are armed."""
        start_trajectory(self.core, trajectory)

    def step(self) -> float:
        """One cycle: the robot to t, the fixes that arrived by t into the loop, the cycle at t; returns t [s]."""
        t = self._k * self.period_s
        self.clock.t_s = t
        self.robot.advance_to(t)
        self.fixes.deliver()
        self.core.cycle(t)
        self._k += 1
        if self.core.startup_failure is not None:
            raise RuntimeError(f"simulated drives failed to arm: {self.core.startup_failure}")
        if self.core.fault is not None:
            raise RuntimeError(f"the daemon faulted in simulation at t = {t:.2f} s: {self.core.fault}")
        return t

    def shut_down(self, timeout_s: float = 0.5) -> None:
        """Zero and IDLE to both drives, as the daemon ends (request_shutdown), stepped until it has sent
        them (at most timeout_s [s]) and one period more, so that the simulated drives take them in;
        after a fault too (then the loop already stopped the drives: this only lets them see it)."""
        self.core.request_shutdown()
        for _ in range(max(1, round(timeout_s / self.period_s))):
            if self.core.stopped.is_set():
                break
            t = self._k * self.period_s
            self.clock.t_s = t
            self.robot.advance_to(t)
            self.core.cycle(t)
            self._k += 1
        self.robot.advance_to(self._k * self.period_s)

    def run_for(self, seconds: float, on_cycle: Callable[[float], None] | None = None) -> None:
        """Step for `seconds` of simulated time [s]."""
        for _ in range(math.floor(seconds / self.period_s + 1e-9)):
            t = self.step()
            if on_cycle is not None:
                on_cycle(t)

    def run_trajectory(self, trajectory: Mapping[str, Any], *, settle_s: float = 1.0, timeout_s: float = 3600.0,
                       on_cycle: Callable[[float], None] | None = None) -> None:
        """Start `trajectory`, step until it has ended and settle_s [s] more have passed (the robot at rest)."""
        self.start(trajectory)
        t_end = math.inf
        t_limit = self.t_s + timeout_s
        while True:
            t = self.step()
            if on_cycle is not None:
                on_cycle(t)
            progress = self.core.trajectory_progress()
            if t_end == math.inf and progress is not None and progress[1] >= 1.0:
                t_end = t
            if t >= t_end + settle_s:
                return
            if t > t_limit:
                raise RuntimeError(f"trajectory {dict(trajectory)} did not end within {timeout_s:g} s")
