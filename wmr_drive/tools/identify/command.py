"""`wmr-drive identify RUN.csv|RUN.mcap`: each wheel's dead time, time constant and gain from a recorded run.

  wmr-drive identify RUN.csv|RUN.mcap [--json] [--config FILE] [--twin OUT.yaml] [--report DIR]
      [--min-step RAD_S] [--max-delay-s S]

Reads the commanded (`<wheel>_cmd_rad_s`) and measured (`<wheel>_rad_s`) wheel speeds of a
`simulate --log` or `record` CSV, or of an MCAP file (`/wheels`), picks the windows where the
command changes by at least --min-step (default a fifth of the largest command), fits each
wheel there (wmr_drive.tools.identify.fit) and prints the result with the windows used and the
fit errors. --config gives the drive type (the loop's own latency, taken off the dead time) and
the control rate; --twin writes that config with a `sim` section holding the dynamics (needs
--config); --report writes a summary and one PNG per wheel. Exit codes: 0 both wheels fitted,
1 a wheel could not be fitted (said why), 2 usage or config error, or an unreadable log.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from wmr_drive.config import ConfigError, ControlConfig, load
from wmr_drive.tools.identify.fit import (
    WheelDynamicsFit,
    fit_wheel_dynamics,
    loop_latency_s,
    model_output,
    select_windows,
)
from wmr_drive.tools.identify.twin import twin_config
from wmr_drive.tools.run_metrics import RunLog, load_run_csv

__all__ = ["WHEELS", "WheelResult", "add_arguments", "identify_log", "run"]

WHEELS = ("right", "left")
MIN_STEP_SHARE = 0.2  # default --min-step: this share of the largest |command| in the log
MIN_STEP_FLOOR_RAD_S = 0.1  # below this a "step" is lost in encoder noise


@dataclass(frozen=True)
class WheelResult:
    """One wheel's outcome: the fit, or why there is none; the windows as index ranges."""

    fit: WheelDynamicsFit | None
    windows: list[tuple[int, int]]
    error: str | None = None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", metavar="RUN", help="a `simulate --log` / `record` CSV, or an MCAP file")
    parser.add_argument("--json", action="store_true", help='print {"dynamics": {"right": {...}, "left": {...}}}')
    parser.add_argument("--config", help="the robot's config: drive type (loop latency), control rate, twin base")
    parser.add_argument("--twin", metavar="OUT.yaml", help="write a simulator config with the identified dynamics")
    parser.add_argument("--report", metavar="DIR", help="write DIR/identify.md and one PNG per wheel")
    parser.add_argument("--min-step", type=float, metavar="RAD_S",
                        help="least command change within 0.2 s that opens a window [rad/s] (default: a fifth "
                        "of the largest command)")
    parser.add_argument("--max-delay-s", type=float, default=0.2, help="longest dead time searched [s] (0.2)")


def _load_log(path: str) -> RunLog:
    if path.lower().endswith(".mcap"):
        from wmr_drive.tools.mcap_log import load_run_mcap

        return load_run_mcap(path)
    return load_run_csv(path)


def _sample_period_s(t_s: np.ndarray) -> float:
    dt = np.diff(t_s)
    dt = dt[np.isfinite(dt) & (dt > 0.0)]
    return float(np.median(dt)) if len(dt) else math.nan


def identify_log(log: RunLog, *, period_s: float, latency_s: float, min_step_rad_s: float | None,
                 max_delay_s: float = 0.2, control_period_s: float | None = None) -> dict[str, WheelResult]:
    """Windows and fit of each wheel of a run log [s, rad/s] (min_step None: MIN_STEP_SHARE of the peak)."""
    t = log["t_s"]
    out: dict[str, WheelResult] = {}
    for wheel in WHEELS:
        u, y = log[f"{wheel}_cmd_rad_s"], log[f"{wheel}_rad_s"]
        peak = float(np.nanmax(np.abs(u))) if np.isfinite(u).any() else 0.0
        step = min_step_rad_s if min_step_rad_s is not None else max(MIN_STEP_FLOOR_RAD_S, MIN_STEP_SHARE * peak)
        windows = select_windows(t, u, min_step_rad_s=step)
        if not windows:
            out[wheel] = WheelResult(None, [], f"the command never changes by {step:.2f} rad/s within 0.2 s: "
                                     "no step to fit (lower --min-step, or record a run with speed steps)")
            continue
        try:
            fit = fit_wheel_dynamics(t, u, y, period_s=period_s, loop_latency_s=latency_s,
                                     max_delay_s=max_delay_s, windows=windows,
                                     control_period_s=control_period_s)
        except ValueError as exc:
            out[wheel] = WheelResult(None, windows, str(exc))
            continue
        out[wheel] = WheelResult(fit, windows)
    return out


def _window_times(log: RunLog, windows: list[tuple[int, int]]) -> list[list[float]]:
    t = log["t_s"]
    return [[round(float(t[i0]), 4), round(float(t[i1 - 1]), 4)] for i0, i1 in windows]


def _as_json(log: RunLog, results: dict[str, WheelResult]) -> dict[str, Any]:
    dynamics: dict[str, Any] = {}
    for wheel, r in results.items():
        entry: dict[str, Any] = asdict(r.fit) if r.fit is not None else {"error": r.error}
        entry["windows_s"] = _window_times(log, r.windows)
        dynamics[wheel] = entry
    return dynamics


def _summary(source: str, log: RunLog, results: dict[str, WheelResult], period_s: float, latency_s: float,
             latency_from: str) -> str:
    lines = [f"identify {source}: {len(log)} samples every {period_s * 1e3:.1f} ms; loop latency "
             f"{latency_s * 1e3:.1f} ms ({latency_from}), taken off the dead time"]
    for wheel, r in results.items():
        spans = ", ".join(f"{a:.2f}-{b:.2f} s" for a, b in _window_times(log, r.windows)) or "none"
        if r.fit is None:
            lines.append(f"{wheel}: no fit: {r.error}")
        else:
            f = r.fit
            lines.append(f"{wheel}: dead time {f.delay_s * 1e3:.1f} ms (total {f.total_delay_s * 1e3:.1f} ms), "
                         f"time constant {f.time_constant_s * 1e3:.1f} ms, gain {f.gain:.3f}")
            lines.append(f"  fit error: free run {f.fit_rms_rad_s:.3f} rad/s RMS, one step "
                         f"{f.one_step_rms_rad_s:.3f} rad/s RMS, over {f.samples} samples")
            if abs(f.gain - 1.0) > 0.05:
                lines.append(f"  gain {f.gain:.3f}: the wheel does not reach its command (friction, a speed "
                             "limit in the drive, a scale error); the simulator's motor does not model it")
        lines.append(f"  windows: {spans}")
    return "\n".join(lines)


def _write_twin(args: argparse.Namespace, results: dict[str, WheelResult]) -> None:
    with open(args.config, encoding="utf-8") as fh:
        doc = yaml.safe_load(fh) or {}
    fits = {w: r.fit for w, r in results.items() if r.fit is not None}
    twin = twin_config(doc, fits)
    Path(args.twin).write_text(yaml.safe_dump(twin, sort_keys=False), encoding="utf-8")
    try:
        load(args.twin)  # the twin must be a valid config
    except ConfigError as exc:
        raise ConfigError(f"--twin: the written twin is no valid config: {exc}") from None


def _write_report(out_dir: str, log: RunLog, results: dict[str, WheelResult], summary: str,
                  periods_s: tuple[float, float]) -> None:
    from wmr_drive.tools.identify.plot import wheel_figure

    folder = Path(out_dir)
    folder.mkdir(parents=True, exist_ok=True)
    t = log["t_s"]
    figures = []
    for wheel, r in results.items():
        if r.fit is None:
            continue
        u, y = log[f"{wheel}_cmd_rad_s"], log[f"{wheel}_rad_s"]
        model = model_output(t, u, y, r.fit, period_s=periods_s[0], windows=r.windows, control_period_s=periods_s[1])
        figures.append(wheel_figure(folder / f"{wheel}.png", wheel, t - t[0], u, y, model, r.windows, r.fit).name)
    body = "# identify\n\n```\n" + summary + "\n```\n" + "".join(f"\n![{n}]({n})\n" for n in figures)
    (folder / "identify.md").write_text(body, encoding="utf-8")


def _loop(config_path: str | None, period_s: float) -> tuple[str | None, float, str]:
    """(drive type, control period [s], where they come from) of the config, or assumed from the log."""
    if config_path is None:
        # A log coarser than the default loop (a `record` CSV at the telemetry rate) was sampled from it.
        control_period_s = min(period_s, 1.0 / ControlConfig().rate_hz)
        return None, control_period_s, "one control period assumed: pass --config for the drive type and rate"
    from wmr_drive.backends.registry import drive_type

    cfg = load(config_path)
    drive = drive_type(cfg)
    return drive, 1.0 / cfg.control.rate_hz, f"{drive}, {config_path}"


def run(args: argparse.Namespace) -> int:
    if args.twin and not args.config:
        print("identify: --twin needs --config FILE (the config the twin is made from)", file=sys.stderr)
        return 2
    try:
        log = _load_log(args.log)
    except (OSError, ValueError, RuntimeError) as exc:
        print(f"identify: {args.log}: {exc}", file=sys.stderr)
        return 2
    period_s = _sample_period_s(log["t_s"]) if len(log) > 1 else math.nan
    if not math.isfinite(period_s):
        print(f"identify: {args.log}: fewer than two samples", file=sys.stderr)
        return 2
    drive, control_period_s, latency_from = _loop(args.config, period_s)
    latency = loop_latency_s(drive, control_period_s)
    results = identify_log(log, period_s=period_s, latency_s=latency, min_step_rad_s=args.min_step,
                           max_delay_s=args.max_delay_s, control_period_s=control_period_s)
    summary = _summary(args.log, log, results, period_s, latency, latency_from)
    if args.json:
        print(json.dumps({"dynamics": _as_json(log, results), "loop_latency_s": latency,
                          "period_s": period_s}, indent=2))
    else:
        print(summary)
    if args.twin:
        _write_twin(args, results)
    if args.report:
        _write_report(args.report, log, results, summary, (period_s, control_period_s))
    return 0 if all(r.fit is not None for r in results.values()) else 1
