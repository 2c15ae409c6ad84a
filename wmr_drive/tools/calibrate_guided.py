"""`wmr-drive calibrate fixes`: the command around the guided run (tools/calibrate_fixes.py).

The config's robot with `localization.enabled` forced on and the fixes of `sim.pose_fixes`, in a
lock-step simulation; the result printed with its sigmas and NIS, and written to the state file
(`--state-file`, else `localization.state_file` or its default) on `--yes` or confirmation.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgspec

from wmr_drive.config import Config, ConfigError
from wmr_drive.tools.calibrate_fixes import GuidedOptions, GuidedReport, format_guided, run_guided
from wmr_drive.tools.calibrate_runs import configured_odometry, simulated_truth
from wmr_drive.tools.lockstep import LockstepSession


def add_fixes_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--radius", type=float, default=1.0, help="figure-8 circle radius [m] (default 1)")
    p.add_argument("--speed", type=float, default=0.2, help="speed [m/s] (default 0.2)")
    p.add_argument("--straight", type=float, default=2.0, help="the straight leg first [m] (default 2)")
    p.add_argument("--max-loops", type=int, default=4, help="at most this many figure-8s (default 4)")
    p.add_argument("--max-sigma-pct", type=float, default=0.3, help="accept when sigma C_r, C_l < this %% (0.3)")
    p.add_argument("--max-sigma-track-pct", type=float, default=0.5, help="and sigma l_a < this %% (0.5)")
    p.add_argument("--seed", type=int, default=None, help="simulation seed (default sim.seed)")
    p.add_argument("--state-file", help="write the calibration here (default: localization.state_file)")
    p.add_argument("--yes", action="store_true", help="write the state file without asking")
    p.add_argument("--json", action="store_true", help="print the result as JSON")


def guided_config(cfg: Config, seed: int | None) -> Config:
    """`cfg` with localization on and the seed set; ConfigError without simulated fixes."""
    if cfg.sim is None or cfg.sim.pose_fixes is None:
        raise ConfigError("sim.pose_fixes: `calibrate fixes` needs the simulated fix source (e.g. "
                          "--set 'sim.pose_fixes={rate_hz: 5, sigma_xy_m: 0.01}')")
    sim = cfg.sim if seed is None else msgspec.structs.replace(cfg.sim, seed=seed)
    return msgspec.structs.replace(cfg, sim=sim, localization=msgspec.structs.replace(cfg.localization, enabled=True))


def _options(args: argparse.Namespace) -> GuidedOptions:
    for name in ("radius", "speed", "straight", "max_sigma_pct", "max_sigma_track_pct"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0.0):
            raise ConfigError(f"--{name.replace('_', '-')}: expected a number > 0, got {value}")
    if args.max_loops < 1:
        raise ConfigError("--max-loops: expected at least 1")
    return GuidedOptions(radius_m=args.radius, speed_m_s=args.speed, straight_m=args.straight,
                         max_loops=args.max_loops, max_sigma_multiplier=args.max_sigma_pct / 100.0,
                         max_sigma_track_fraction=args.max_sigma_track_pct / 100.0)


def save_state(cfg: Config, report: GuidedReport, path: Path) -> None:
    """The estimated calibration into the state file the daemon loads as its prior."""
    from wmr_drive.runtime.calibration_store import record_from_status, save_calibration

    record = record_from_status(report.status, cfg.robot.id, cfg.robot.wheel_radius_m, time.time())
    try:
        save_calibration(path, record)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot write the calibration: {exc.strerror}") from None


def _confirm(path: Path, ask: Callable[[str], str]) -> bool:
    try:
        return ask(f"write the calibration to {path}? [y/N] ").strip().lower() in ("y", "yes")
    except EOFError:
        return False


def run_fixes(args: argparse.Namespace, cfg: Config, ask: Callable[[str], str] = input) -> int:
    from wmr_drive.cli.localization_setup import state_file_path

    opts = _options(args)
    sim_cfg = guided_config(cfg, args.seed)

    def progress(text: str) -> None:
        if not args.json:
            print(text, file=sys.stderr, flush=True)

    with LockstepSession(sim_cfg) as session:
        report = run_guided(session, opts, progress)
    truth = simulated_truth(sim_cfg)
    path = Path(args.state_file).expanduser() if args.state_file else state_file_path(cfg)
    if args.json:
        s = report.status
        out: dict[str, Any] = {
            "accepted": report.accepted, "reasons": report.reasons, "loops": report.loops,
            "sim_time_s": round(report.sim_time_s, 2), "estimate": msgspec.to_builtins(s),
            "error_fraction": dict(zip(("right", "left", "track"), report.result.relative_to(truth), strict=True)),
        }
        print(json.dumps(out, indent=2))
    else:
        print(format_guided(report, configured_odometry(cfg), truth))
    if report.accepted and (args.yes or (not args.json and _confirm(path, ask))):
        save_state(cfg, report, path)
        if not args.json:
            print(f"calibration written to {path}")
    return 0 if report.accepted else 1
