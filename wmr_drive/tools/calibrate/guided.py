"""`wmr-drive calibrate fixes`: the command around the guided run (tools/calibrate/fixes.py).

The config's robot with `localization.enabled` forced on and the fixes of `sim.pose_fixes`, in a
lock-step simulation, or with `--live` the robot of the config in real time, the fixes arriving on
`<prefix>/fix` over Zenoh (tools/calibrate/fixes_live.py); the result printed with its sigmas and
NIS, and written to the state file (`--state-file`, else `localization.state_file` or its default)
on `--yes` or confirmation.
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

from wmr_drive.config import Config, ConfigError, check_localization
from wmr_drive.tools.calibrate.fixes import GuidedOptions, GuidedReport, format_guided, run_guided
from wmr_drive.tools.calibrate.runs import configured_odometry, simulated_truth
from wmr_drive.tools.lockstep import LockstepSession


def add_fixes_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--radius", type=float, default=1.0, help="figure-8 circle radius [m] (default 1)")
    p.add_argument("--speed", type=float, default=0.2, help="speed [m/s] (default 0.2)")
    p.add_argument("--straight", type=float, default=2.0, help="the straight leg first [m] (default 2)")
    p.add_argument("--max-loops", type=int, default=4, help="at most this many figure-8s (default 4)")
    p.add_argument("--max-sigma-pct", type=float, default=0.3, help="accept when sigma C_r, C_l < this %% (0.3)")
    p.add_argument("--max-sigma-track-pct", type=float, default=0.5, help="and sigma l_a < this %% (0.5)")
    p.add_argument("--nis-band", type=float, nargs=2, default=(0.8, 1.3), metavar=("LO", "HI"),
                   help="and the recent NIS per dof within [LO, HI] (default 0.8 1.3: the noise model fits)")
    p.add_argument("--seed", type=int, default=None, help="simulation seed (default sim.seed)")
    p.add_argument("--live", action="store_true",
                   help="drive the config's robot in real time, fixes from <prefix>/fix over Zenoh (the daemon "
                        "must not be running: this process owns the bus)")
    p.add_argument("--init-timeout", type=float, default=10.0,
                   help="--live: abort when no fix has initialised the filter within this [s] (default 10)")
    p.add_argument("--fix-timeout", type=float, default=2.0,
                   help="--live: abort when no fix was accepted for this long while driving [s] (default 2)")
    p.add_argument("--state-file", help="write the calibration here (default: localization.state_file)")
    p.add_argument("--yes", action="store_true", help="write the state file without asking")
    p.add_argument("--json", action="store_true", help="print the result as JSON")


def guided_config(cfg: Config, seed: int | None, *, live: bool = False) -> Config:
    """`cfg` with localization on and the seed set; ConfigError without simulated fixes (in lock-step)
    or when the localization's bounds exclude the configured geometry (checked only with it on)."""
    on = msgspec.structs.replace(cfg, localization=msgspec.structs.replace(cfg.localization, enabled=True))
    try:
        check_localization(on)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if live:  # the fixes come from the user's source (or the embedded simulator's sim.pose_fixes)
        return on
    if cfg.sim is None or cfg.sim.pose_fixes is None:
        raise ConfigError("sim.pose_fixes: `calibrate fixes` needs the simulated fix source (e.g. "
                          "--set 'sim.pose_fixes={rate_hz: 5, sigma_xy_m: 0.01}')")
    sim = cfg.sim if seed is None else msgspec.structs.replace(cfg.sim, seed=seed)
    return msgspec.structs.replace(on, sim=sim)


def _options(args: argparse.Namespace) -> GuidedOptions:
    for name in ("radius", "speed", "straight", "max_sigma_pct", "max_sigma_track_pct", "init_timeout", "fix_timeout"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0.0):
            raise ConfigError(f"--{name.replace('_', '-')}: expected a number > 0, got {value}")
    if args.max_loops < 1:
        raise ConfigError("--max-loops: expected at least 1")
    lo, hi = args.nis_band
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo < hi):
        raise ConfigError(f"--nis-band: expected 0 <= LO < HI, got {lo} {hi}")
    return GuidedOptions(radius_m=args.radius, speed_m_s=args.speed, straight_m=args.straight,
                         max_loops=args.max_loops, max_sigma_multiplier=args.max_sigma_pct / 100.0,
                         max_sigma_track_fraction=args.max_sigma_track_pct / 100.0, nis_band=(lo, hi))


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


def _guided_run(args: argparse.Namespace, cfg: Config, opts: GuidedOptions,
                progress: Callable[[str], None]) -> GuidedReport:
    if not args.live:
        with LockstepSession(cfg) as session:
            return run_guided(session, opts, progress)
    from wmr_drive.tools.calibrate.fixes_live import LiveFixSession

    with LiveFixSession(cfg, init_timeout_s=args.init_timeout, fix_timeout_s=args.fix_timeout,
                        progress=progress) as live:
        live.start()
        return run_guided(live, opts, progress)


def run_fixes(args: argparse.Namespace, cfg: Config, ask: Callable[[str], str] = input) -> int:
    """Exit 0 accepted, 1 not accepted, 3 a live run aborted (the robot stopped); ConfigError: 2."""
    from wmr_drive.cli.localization_setup import state_file_path
    from wmr_drive.tools.calibrate.live import RunAborted

    opts = _options(args)
    run_cfg = guided_config(cfg, args.seed, live=args.live)

    def progress(text: str) -> None:
        if not args.json:
            print(text, file=sys.stderr, flush=True)

    try:
        report = _guided_run(args, run_cfg, opts, progress)
    except RunAborted as exc:  # the robot was stopped (zero, drives disabled) on the way out
        print(f"calibrate fixes: {exc}; the robot was stopped, nothing written", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print("calibrate fixes: interrupted; the robot was stopped, nothing written", file=sys.stderr)
        raise
    truth = None if args.live else simulated_truth(run_cfg)  # a real robot's truth is unknown
    path = Path(args.state_file).expanduser() if args.state_file else state_file_path(cfg)
    if args.json:
        s = report.status
        out: dict[str, Any] = {
            "accepted": report.accepted, "reasons": report.reasons, "loops": report.loops,
            "time_s" if args.live else "sim_time_s": round(report.duration_s, 2),
            "estimate": msgspec.to_builtins(s),
        }
        if truth is not None:
            out["error_fraction"] = dict(zip(("right", "left", "track"), report.result.relative_to(truth),
                                             strict=True))
        print(json.dumps(out, indent=2))
    else:
        print(format_guided(report, configured_odometry(cfg), truth, opts))
    if report.accepted and (args.yes or (not args.json and _confirm(path, ask))):
        save_state(cfg, report, path)
        if not args.json:
            print(f"calibration written to {path}")
    return 0 if report.accepted else 1
