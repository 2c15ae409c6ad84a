"""One lock-step soak: trajectories, faults injected at random, resets; judged on the drives' own commands.

`Soak` is the `on_cycle` hook of `wmr_drive.cli.app.simulate`. It runs episodes, each one:
track a trajectory (the diagonal, back and forth, or a circle, alternating) for a random
time, inject a random fault (a simulator fault or an e-stop), check that every emulated drive
commands zero within the fault's deadline (ground truth: what the drive drives its motor at,
never the daemon's estimate), clear the fault, reset until the daemon re-arms, start the next
trajectory. It also samples memory (tracemalloc), threads and file descriptors after the
warm-up and at the end.

Deadlines, from injection to every drive commanding zero: while the bus still carries the
daemon's frames, the slowest detection (the feedback timeout, or for a drive error the period
at which the drive reports its errors) plus two cycles and 20 ms of margin; when the daemon is
cut off from the drives, the drives' own protection (watchdog / heartbeat consumer / serial
timeout) plus the same margin.
"""

from __future__ import annotations

import math
import os
import random
import threading
import tracemalloc
from dataclasses import dataclass, field
from typing import Any

from wmr_drive.core.state_machine import EStop, Reset, StartTrajectory

# name -> (fault key, value): the simulator faults (sim_bus.faults) and the e-stop command.
FAULTS: dict[str, tuple[str, Any]] = {
    "silence right": ("silence", ["right"]),
    "silence left": ("silence", ["left"]),
    "error right": ("error", ["right"]),
    "error left": ("error", ["left"]),
    "drop all": ("drop_fraction", 1.0),
    "bus stopped": ("bus_stopped", True),
    "delay 0.2 s": ("delay_s", 0.2),
    "corrupt all": ("corrupt_fraction", 1.0),
    "e-stop": ("", None),
}


@dataclass
class Verdict:
    """What the soak saw; `problems` must be empty."""

    faults: dict[str, int] = field(default_factory=dict)  # name -> times injected
    worst_stop_s: dict[str, float] = field(default_factory=dict)  # name -> slowest injection-to-zero [s]
    episodes: int = 0
    problems: list[str] = field(default_factory=list)
    memory_growth_b: int | None = None
    threads: tuple[int, int] | None = None  # (after warm-up, at the end)
    fds: tuple[int, int] | None = None


def _open_fds() -> int:
    return len(os.listdir("/proc/self/fd"))


class Soak:
    """The on_cycle hook: see the module docstring. `cut_off` names the faults that cut the daemon off."""

    def __init__(self, *, duration_s: float, seed: int, feedback_timeout_s: float, error_report_s: float,
                 own_timeout_s: float, cut_off: frozenset[str], warm_up_s: float = 60.0,
                 period_s: float = 0.01) -> None:
        self.rng = random.Random(seed)
        self.duration_s = duration_s
        self.period_s = period_s
        self.warm_up_s = warm_up_s
        self.cut_off = cut_off
        self.bus_deadline_s = feedback_timeout_s + 2 * period_s + 0.02
        self.error_deadline_s = max(feedback_timeout_s, error_report_s) + 2 * period_s + 0.02
        self.own_deadline_s = own_timeout_s + 2 * period_s + 0.02
        self.verdict = Verdict()
        self.phase = "arming"
        self.t_next_s = 0.0  # when the current phase acts next [s]
        self.fault: str | None = None
        self.t_inject_s = 0.0
        self.stopped = False
        self.reset_future: Any = None
        self.reset_tries = 0
        self.leg = 0
        self.baseline_b = 0

    # ------------------------------------------------------------------ the hook
    def __call__(self, t_s: float, core: Any, robot: Any) -> None:
        if self.phase == "faulted":
            self._judge(t_s, robot)
        if t_s >= self.t_next_s - 1e-9:
            getattr(self, f"_on_{self.phase}")(t_s, core, robot)
        if abs(t_s - self.warm_up_s) < self.period_s / 2:
            self._take_baseline()
        if t_s >= self.duration_s - 1.5 * self.period_s and self.verdict.memory_growth_b is None:
            self._take_final()

    # ------------------------------------------------------------------ episodes
    def _on_arming(self, t_s: float, core: Any, robot: Any) -> None:
        if core.state == "IDLE" or core.state == "TRACKING":
            self._start_leg(t_s, core)
        elif core.state in ("FAULT", "ESTOP"):
            self.verdict.problems.append(f"{t_s:.2f} s: start-up failed: {core.fault}")
            self.phase, self.t_next_s = "done", math.inf
        else:
            self.t_next_s = t_s + 0.1

    def _start_leg(self, t_s: float, core: Any) -> None:
        sample = core.latest_sample()
        x, y = sample.x_m, sample.y_m
        self.leg += 1
        if self.leg % 2:
            sign = 1.0 if self.leg % 4 == 1 else -1.0  # the diagonal, there and back
            spec: dict[str, Any] = {"kind": "line", "end": [x + sign * 3.0, y + sign * 3.0], "speed": 0.3}
        else:
            spec = {"kind": "circle", "radius": 1.0, "speed": 0.3, "direction": self.rng.choice(["ccw", "cw"])}
        core.submit(StartTrajectory(core.validate_trajectory(spec)))
        self.phase, self.t_next_s = "running", t_s + self.rng.uniform(1.0, 15.0)

    def _on_running(self, t_s: float, core: Any, robot: Any) -> None:
        if core.state not in ("TRACKING", "IDLE"):
            self.verdict.problems.append(f"{t_s:.2f} s: {core.state} without an injected fault: {core.fault}")
        name = self.rng.choice(sorted(FAULTS))
        key, value = FAULTS[name]
        if key:
            robot.faults.set(key, value)
        else:
            core.submit(EStop())
        self.fault, self.t_inject_s, self.stopped = name, t_s, False
        self.verdict.faults[name] = self.verdict.faults.get(name, 0) + 1
        self.phase, self.t_next_s = "faulted", t_s + self.rng.uniform(1.0, 3.0)

    def _judge(self, t_s: float, robot: Any) -> None:
        if self.stopped:
            return
        assert self.fault is not None
        deadline_s = (self.own_deadline_s if self.fault in self.cut_off
                      else self.error_deadline_s if self.fault.startswith("error") else self.bus_deadline_s)
        took_s = t_s - self.t_inject_s
        zero = all(c == 0.0 for c in drive_commands(robot))
        if zero:
            self.verdict.worst_stop_s[self.fault] = max(took_s, self.verdict.worst_stop_s.get(self.fault, 0.0))
        if took_s > deadline_s + 1e-9:
            self.verdict.problems.append(f"{self.t_inject_s:.2f} s: {self.fault}: drives commanded "
                                         f"{drive_commands(robot)} {took_s:.3f} s after it "
                                         f"(deadline {deadline_s:.3f} s)")
        self.stopped = zero or took_s > deadline_s + 1e-9  # judged once

    def _on_faulted(self, t_s: float, core: Any, robot: Any) -> None:
        if core.state not in ("FAULT", "ESTOP"):
            self.verdict.problems.append(f"{t_s:.2f} s: {self.fault}: the daemon never faulted ({core.state})")
        robot.faults.clear()
        self.reset_tries = 0
        self.phase, self.t_next_s = "resetting", t_s + 0.5

    def _on_resetting(self, t_s: float, core: Any, robot: Any) -> None:
        if core.state == "IDLE":
            self.verdict.episodes += 1
            self._start_leg(t_s, core)
            return
        if self.reset_future is None or self.reset_future.done():
            self.reset_tries += 1
            if self.reset_tries > 20:  # 10 s: the daemon must re-arm once the cause is gone
                self.verdict.problems.append(f"{t_s:.2f} s: {self.fault}: no re-arm after clearing: {core.fault}")
                self.phase, self.t_next_s = "done", math.inf
                return
            self.reset_future = core.submit(Reset())
        self.t_next_s = t_s + 0.5

    def _on_done(self, t_s: float, core: Any, robot: Any) -> None:
        self.t_next_s = math.inf

    # ------------------------------------------------------------------ resources
    def _take_baseline(self) -> None:
        if tracemalloc.is_tracing():
            self.baseline_b = tracemalloc.get_traced_memory()[0]
        self._threads0, self._fds0 = threading.active_count(), _open_fds()

    def _take_final(self) -> None:
        self.verdict.memory_growth_b = (tracemalloc.get_traced_memory()[0] - self.baseline_b
                                        if tracemalloc.is_tracing() else 0)
        self.verdict.threads = (self._threads0, threading.active_count())
        self.verdict.fds = (self._fds0, _open_fds())


def drive_commands(robot: Any) -> list[float]:
    """What each emulated drive drives its motor at now: wheel rad/s (CAN), counts/s (RoboClaw)."""
    if hasattr(robot, "axes"):
        return [a.wheel_command_rad_s for a in robot.axes.values()]
    return [float(robot.wheel_command_counts_s(w)) for w in ("right", "left")]
