"""How `calibrate` drives one run and how a run's true end is measured.

`SimRunner`: every run is a fresh lock-step simulation of the config (the mark at the origin,
heading +x), with the run's odometry parameters as the believed robot and a seed of its own (the
slip noise differs from run to run as on a real floor). The measurers: ground truth
(`--from-truth`, simulator only), a file of measurements in run order (`--measurements FILE`),
or the operator at the prompt.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import msgspec
import yaml

from wmr_drive.config import Config, ConfigError
from wmr_drive.tools.calibrate.umbmark import RunEnd
from wmr_drive.tools.calibrate.umbmark_formulas import Odometry, Point
from wmr_drive.tools.lockstep import LockstepSession


class InputEnded(ConfigError):
    """The operator's input (stdin) ended before the answer a run waits for: the calibration stops (exit 2)."""


def with_odometry(cfg: Config, odometry: Odometry) -> Config:
    """`cfg` with the believed C_r, C_l, l_a replaced (the robot section only; the truth stays)."""
    robot = msgspec.structs.replace(cfg.robot, right_radius_multiplier=odometry.right_radius_multiplier,
                                    left_radius_multiplier=odometry.left_radius_multiplier,
                                    track_half_width_m=odometry.track_half_width_m)
    return msgspec.structs.replace(cfg, robot=robot)


def configured_odometry(cfg: Config) -> Odometry:
    r = cfg.robot
    return Odometry(r.right_radius_multiplier, r.left_radius_multiplier, r.track_half_width_m)


def simulated_truth(cfg: Config) -> Odometry:
    """The simulated robot's true C_r, C_l, l_a, relative to the configured nominal radius."""
    if cfg.sim is None:
        raise ConfigError("sim: the simulated truth needs a `sim` section")
    s, r = cfg.sim, cfg.robot
    # A constant slip is a smaller effective radius (docs/calibration.md §2.2).
    return Odometry(s.right_wheel_radius_m * (1.0 - s.right_slip_fraction) / r.wheel_radius_m,
                    s.left_wheel_radius_m * (1.0 - s.left_slip_fraction) / r.wheel_radius_m,
                    s.track_half_width_m if s.track_half_width_m is not None else r.track_half_width_m)


class SimRunner:
    """Runs in lock-step simulation; seed: of the first run (each run adds one)."""

    def __init__(self, cfg: Config, *, seed: int = 0, settle_s: float = 1.0) -> None:
        if cfg.sim is None:
            raise ConfigError("sim: running calibration in simulation needs a `sim` section")
        # The truth is pinned before the runs change the belief: an unset sim.track_half_width_m
        # means "the believed one", which would otherwise follow every new l_a the calibration tries.
        truth_track = cfg.sim.track_half_width_m or cfg.robot.track_half_width_m
        self._cfg = msgspec.structs.replace(cfg, sim=msgspec.structs.replace(
            cfg.sim, start_pose=(0.0, 0.0, 0.0), track_half_width_m=truth_track))
        self._seed = seed
        self._settle_s = settle_s
        self.runs = 0
        self.sim_time_s = 0.0

    def drive(self, trajectory: Mapping[str, Any], odometry: Odometry, label: str) -> RunEnd:
        cfg = with_odometry(self._cfg, odometry)
        assert cfg.sim is not None
        cfg = msgspec.structs.replace(cfg, sim=msgspec.structs.replace(cfg.sim, seed=self._seed + self.runs))
        self.runs += 1
        with LockstepSession(cfg) as session:
            session.run_trajectory(trajectory, settle_s=self._settle_s)
            sample = session.sample
            truth = session.truth
            self.sim_time_s += session.t_s
        assert sample is not None
        return RunEnd(odometry=(sample.x_m, sample.y_m), truth=(truth[0], truth[1]))


class TruthMeasurer:
    """The simulator's ground truth as the measurement (`--from-truth`); records what it measured."""

    def __init__(self) -> None:
        self.record: list[dict[str, Any]] = []

    def measure(self, label: str, end: RunEnd) -> Point:
        if end.truth is None:
            raise ConfigError("--from-truth: ground truth is known in the simulator only")
        self.record.append({"run": label, "x_m": end.truth[0], "y_m": end.truth[1]})
        return end.truth


def _point(entry: Any, where: str) -> tuple[str | None, Point]:
    if isinstance(entry, Mapping):
        label = entry.get("run")
        x, y = entry.get("x_m"), entry.get("y_m")
    elif isinstance(entry, Sequence) and not isinstance(entry, str) and len(entry) == 2:
        label, (x, y) = None, entry
    else:
        raise ConfigError(f"{where}: expected [x_m, y_m] or {{run, x_m, y_m}}, got {entry!r}")
    if not all(isinstance(v, int | float) and math.isfinite(v) for v in (x, y)):
        raise ConfigError(f"{where}: x_m and y_m must be finite numbers, got {entry!r}")
    return (None if label is None else str(label)), (float(x), float(y))  # type: ignore[arg-type]


class FileMeasurer:
    """Measurements from a YAML/JSON list in run order (each [x_m, y_m], or {run, x_m, y_m} checked
    against the run's label); when it runs out, `then` measures (the prompt), or it is an error."""

    def __init__(self, path: str, then: Callable[[str, RunEnd], Point] | None = None) -> None:
        try:
            raw = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
        except (OSError, yaml.YAMLError) as exc:
            raise ConfigError(f"--measurements {path}: {exc}") from None
        if isinstance(raw, Mapping):
            raw = raw.get("measurements")
        if not isinstance(raw, list):
            raise ConfigError(f"--measurements {path}: expected a list of measurements (or {{measurements: [...]}})")
        self._path = path
        self._used = 0  # entries taken so far
        self._entries: Iterator[tuple[int, Any]] = iter(enumerate(raw))
        self._then = then

    def measure(self, label: str, end: RunEnd) -> Point:
        item = next(self._entries, None)
        if item is None:
            if self._then is None:
                raise ConfigError(f"--measurements {self._path}: no measurement left for {label}")
            try:
                return self._then(label, end)
            except InputEnded as exc:
                raise InputEnded(f"--measurements {self._path}: ran out ({self._used} given) and then {exc}") from None
        i, entry = item
        self._used = i + 1
        got_label, point = _point(entry, f"--measurements {self._path}[{i}]")
        if got_label is not None and got_label != label:
            raise ConfigError(f"--measurements {self._path}[{i}]: is for {got_label!r}, the run is {label!r}")
        return point


def prompt_measurement(label: str, end: RunEnd, ask: Callable[[str], str] = input) -> Point:
    """Ask the operator for the true end position of a run, in the start frame."""
    while True:
        try:
            text = ask(f"{label}: odometry ended at x {end.odometry[0]:+.3f} y {end.odometry[1]:+.3f} m; "
                       "measured end `x y` [m] from the mark (x forward, y left): ")
        except EOFError:
            raise InputEnded(f"the input ended (EOF) before the measured end of {label} was typed") from None
        parts = text.replace(",", " ").split()
        try:
            x, y = (float(p) for p in parts)
        except ValueError:
            print("  two numbers, please: x y (metres)")
            continue
        if math.isfinite(x) and math.isfinite(y):
            return (x, y)


def write_measurements(path: str, record: list[dict[str, Any]]) -> None:
    Path(path).write_text(json.dumps({"measurements": record}, indent=1) + "\n", encoding="utf-8")
