"""`wmr-drive calibrate`: calibrate the odometry (C_r, C_l, l_a); the robot config is never rewritten.

  wmr-drive calibrate --config robot.yaml umbmark [--from-truth | --measurements FILE] [...]
      without fixes: straight runs then UMBmark CW/CCW squares on odometry, iterated until
      alpha and beta are small; Borenstein's E_max before and after; prints a config snippet.
  wmr-drive calibrate --config robot.yaml fixes [--live] [--yes] [--state-file PATH] [...]
      with fixes: a straight leg, then figure-8s until the estimator's sigmas are below the
      acceptance thresholds; prints the result with its sigmas and NIS; writes the state file
      (the daemon's prior at its next start) on --yes or confirmation.

The runs are simulated in lock-step from the config's `sim` section (the truth as configured
there: worn wheels, track, slip noise; the fixes from `sim.pose_fixes`); `--from-truth` takes
UMBmark's measurements from ground truth, otherwise the operator types each run's measured end
(or gives them all in `--measurements`). `umbmark --live` drives the robot of the config (real
drives, or the embedded simulator) in real time instead, the operator putting it on the mark
before each run (tools/calibrate/live.py); `fixes --live` drives the guided run on it in real
time, the fixes arriving on `<prefix>/fix` over Zenoh from the user's source, or from the
embedded simulator's `sim.pose_fixes` (tools/calibrate/fixes_live.py). Neither may run while the
daemon does (it owns the bus). Exit codes: 0 done (accepted), 1 not converged (not accepted),
2 usage or config error, or the operator's input (stdin) ended before a run's confirmation or
measurement (every run's daemon is stopped before its measurement is asked for), 3 a
`fixes --live` run aborted (no fix, estimator lost, drives; stopped).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from dataclasses import asdict
from typing import Any

from wmr_drive.config import ConfigError, load
from wmr_drive.tools.calibrate.guided import add_fixes_arguments, run_fixes
from wmr_drive.tools.calibrate.runs import (
    FileMeasurer,
    InputEnded,
    SimRunner,
    TruthMeasurer,
    configured_odometry,
    prompt_measurement,
    simulated_truth,
    write_measurements,
)
from wmr_drive.tools.calibrate.umbmark import RunEnd, UmbmarkOptions, UmbmarkReport, format_report, run_umbmark
from wmr_drive.tools.calibrate.umbmark_formulas import Point


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", required=True, help="robot config YAML file (with a `sim` section)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY.PATH=VALUE",
                        help="override a config value (parsed as YAML)")
    sub = parser.add_subparsers(dest="calibrate_method", metavar="METHOD", required=True)
    p = sub.add_parser("umbmark", help="without fixes: straight runs and UMBmark squares (docs/calibration.md)")
    source = p.add_mutually_exclusive_group()
    source.add_argument("--from-truth", action="store_true", help="simulator: measure each run from ground truth")
    p.add_argument("--live", action="store_true",
                   help="drive the config's robot in real time (the daemon must not be running); measure by hand")
    source.add_argument("--measurements", metavar="FILE",
                        help="the measured ends in run order (YAML/JSON list of [x_m, y_m]); then the prompt")
    p.add_argument("--record", metavar="FILE", help="with --from-truth: write the measurements taken (replayable)")
    p.add_argument("--side", type=float, default=1.5, help="square side L [m] (default 1.5)")
    p.add_argument("--distance", type=float, default=4.0, help="straight run length D [m] (default 4)")
    p.add_argument("--speed", type=float, default=0.3, help="speed along the legs [m/s] (default 0.3)")
    p.add_argument("--runs", type=int, default=5, help="squares per direction per pass (default 5)")
    p.add_argument("--straight-runs", type=int, default=3, help="straight runs per pass (default 3)")
    p.add_argument("--passes", type=int, default=3, help="at most this many straight + UMBmark passes (default 3)")
    p.add_argument("--min-passes", type=int, default=3,
                   help="at least this many, even when alpha and beta are small earlier (default 3: they are averaged)")
    p.add_argument("--threshold-deg", type=float, default=0.1, help="done when |alpha|, |beta| are below (0.1)")
    p.add_argument("--no-baseline", action="store_true", help="skip the E_max-before pass with the starting values")
    p.add_argument("--verify", action="store_true",
                   help="one more UMBmark pass with the result, so E_max after is the result's (2 x --runs runs; "
                        "without it E_max after is the last pass's, measured with that pass's parameters)")
    p.add_argument("--seed", type=int, default=None, help="simulation: seed of the first run (default sim.seed)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    add_fixes_arguments(sub.add_parser(
        "fixes", help="with fixes: a guided straight + figure-8 run (the estimator); --live on the robot"))


def _options(args: argparse.Namespace) -> UmbmarkOptions:
    for name in ("side", "distance", "speed", "threshold_deg"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0.0):
            raise ConfigError(f"--{name.replace('_', '-')}: expected a number > 0, got {value}")
    for name in ("runs", "straight_runs", "passes", "min_passes"):
        if getattr(args, name) < 1:
            raise ConfigError(f"--{name.replace('_', '-')}: expected at least 1")
    return UmbmarkOptions(side_m=args.side, distance_m=args.distance, speed_m_s=args.speed, runs=args.runs,
                          straight_runs=args.straight_runs, max_passes=args.passes,
                          min_passes=min(args.min_passes, args.passes),
                          threshold_rad=math.radians(args.threshold_deg), baseline=not args.no_baseline,
                          verify=args.verify)


class _Prompt:
    def measure(self, label: str, end: RunEnd) -> Point:
        return prompt_measurement(label, end)


def report_json(report: UmbmarkReport) -> dict[str, Any]:
    return {
        "start": asdict(report.start),
        "result": None if report.result is None else asdict(report.result),
        "converged": report.converged,
        "averaged_passes": report.averaged,
        "e_max_before_m": report.e_max_before_m,
        "e_max_after_m": report.e_max_after_m,
        "e_max_after_with_result": report.verification is not None,  # else: the last pass's parameters
        "e_max_after_parameters": None if report.e_max_after_odometry is None else asdict(report.e_max_after_odometry),
        "passes": [{"straight": {"right_scale": s.right_scale, "left_scale": s.left_scale},
                    "alpha_rad": u.alpha_rad, "beta_rad": u.beta_rad, "e_max_m": u.e_max_m,
                    "estimate": asdict(u.corrected)}
                   for s, u in report.passes],
    }


def quiet_drivers(args: argparse.Namespace) -> None:
    """Every run builds the drives afresh: their start-up banner once per run is noise unless -v."""
    if not getattr(args, "verbose", False):
        logging.getLogger("drivers").setLevel(logging.WARNING)


def run(args: argparse.Namespace) -> int:
    quiet_drivers(args)
    cfg = load(args.config, args.overrides)
    live = getattr(args, "live", False)
    if cfg.sim is None and not live:
        raise ConfigError(f"{args.config}: calibrate drives the simulated robot of the `sim` section; this config "
                          f"has none (on a real robot: `{args.calibrate_method} --live`)")
    if args.calibrate_method == "fixes":
        return run_fixes(args, cfg)
    if live and args.from_truth:
        raise ConfigError("--live: the robot's truth is measured by hand (--measurements FILE or the prompt)")
    opts = _options(args)
    truth_measurer = TruthMeasurer() if args.from_truth else None
    measurer: Any = truth_measurer or (FileMeasurer(args.measurements, prompt_measurement) if args.measurements
                                       else _Prompt())
    runner: Any
    if live:
        from wmr_drive.tools.calibrate.live import LiveRunner, press_enter

        runner = LiveRunner(cfg, press_enter)
    else:
        assert cfg.sim is not None
        runner = SimRunner(cfg, seed=cfg.sim.seed if args.seed is None else args.seed)

    def progress(text: str) -> None:
        if not args.json:
            print(text, file=sys.stderr, flush=True)

    try:
        report = run_umbmark(runner, measurer, configured_odometry(cfg), opts, progress)
    except InputEnded as exc:  # every run's daemon is closed (zero, drives disabled) before its measurement
        stopped = "; the robot is stopped (zero velocity, drives disabled)" if live else ""
        raise ConfigError(f"calibrate umbmark: {exc}; nothing calibrated{stopped}. Give every measured end in "
                          "--measurements FILE, or answer at the prompt") from None
    if args.record and truth_measurer is not None:
        write_measurements(args.record, truth_measurer.record)
    truth = simulated_truth(cfg) if args.from_truth else None
    if args.json:
        out = report_json(report)
        out["runs"] = runner.runs
        if not live:
            out["sim_time_s"] = round(runner.sim_time_s, 3)
        if truth is not None and report.result is not None:
            out["truth"] = asdict(truth)
            out["error_fraction"] = dict(zip(("right", "left", "track"), report.result.relative_to(truth), strict=True))
        print(json.dumps(out, indent=2))
    else:
        print(format_report(report, truth))
    return 0 if report.converged else 1
