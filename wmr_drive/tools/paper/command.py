"""`wmr-drive paper --out DIR`: rerun the seed paper's experiments and write a report.

Every run goes through `wmr_drive.cli.app.simulate` (daemon loop, ODrive driver, CAN frames on a
virtual bus, emulated ODrives, plant) on the paper's line (0, 0) -> (10, 10) at 0.1 m/s, with
ideal actuators and exact encoders (docs/controllers.md §8) and limits opened wide enough never to
bind (the paper's controllers ask for up to ~206 rad/s at a wheel for one cycle).
Writes DIR/report.md, DIR/report.json, DIR/runs/<run>.csv and the figures DIR/fig8.png,
DIR/fig9.png and DIR/diagonal.png (PNG, when matplotlib is installed).
The experiments: wmr_drive.tools.paper.runs; metric definitions: wmr_drive.tools.run_metrics;
the published values and verdicts: wmr_drive.tools.paper.published; the report:
wmr_drive.tools.paper.report and wmr_drive.tools.paper.reading.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import dataclasses
import importlib.util
import json
import math
import multiprocessing
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from wmr_drive.tools.paper import published as paper_published
from wmr_drive.tools.paper.reading import reading
from wmr_drive.tools.paper.report import PaperResult, RunResult, render_report
from wmr_drive.tools.paper.runs import BASE_OVERRIDES, GROUPS, SPEED_M_S, PaperRun, paper_runs
from wmr_drive.tools.run_metrics import (
    CONVERGENCE_DISTANCE_M,
    SETTLE_DISTANCE_M,
    SETTLE_HEADING_RAD,
    RunLog,
    load_run_csv,
    run_metrics,
)

__all__ = [
    "BASE_OVERRIDES",
    "GROUPS",
    "PaperRun",
    "add_arguments",
    "paper_runs",
    "reproduce",
    "run",
]

DEFAULT_CONFIG = Path(__file__).resolve().parents[3] / "config" / "sim.yaml"
FULL_END_M = (10.0, 10.0)
FULL_DURATION_S = 150.0  # the 141.4 s line plus 8.6 s at rest
SHORT_END_M = (math.sqrt(0.5), math.sqrt(0.5))  # a 1 m diagonal (10 s) for tests
SHORT_DURATION_S = 15.0


# ---------------------------------------------------------------------------- running
def _simulate_one(config_path: str, overrides: Sequence[str], trajectory: Mapping[str, Any],
                  duration_s: float, csv_path: str) -> tuple[dict[str, Any], RunLog]:
    """One run in a worker process (top level: it is pickled): simulate's summary and the log read back."""
    from wmr_drive.cli import app
    from wmr_drive.config import load

    cfg = load(config_path, overrides)
    summary = app.simulate(cfg, trajectory, duration_s, log_path=csv_path)
    return summary, load_run_csv(csv_path)


def reproduce(
    out_dir: str | Path,
    *,
    short: bool = False,
    duration_s: float | None = None,
    jobs: int = 2,
    config_path: str | Path | None = None,
    readme_figure: str | Path | None = None,
    published: str | Path | None = None,
    progress: Callable[[str], None] | None = None,
) -> PaperResult:
    """Run every experiment, compute the tables, draw the figures, write report.md/.json.

    published: a YAML file of the paper's values laid out as wmr_drive/tools/paper/published.yaml
    (default: that file, shipped as package data).
    """
    wall0 = time.perf_counter()
    out = Path(out_dir)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    end = SHORT_END_M if short else FULL_END_M
    trajectory: dict[str, Any] = {"kind": "line", "start": [0.0, 0.0], "end": list(end), "speed": SPEED_M_S}
    duration = duration_s if duration_s is not None else (SHORT_DURATION_S if short else FULL_DURATION_S)
    cfg_path = str(config_path or DEFAULT_CONFIG)
    from wmr_drive.config import load

    specs = paper_runs()
    for spec in specs:  # fail on a bad config before starting any worker
        load(cfg_path, spec.overrides())
    # spawn: workers start clean (no inherited threads or bus state from the caller).
    ctx = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(max_workers=max(1, jobs), mp_context=ctx) as pool:
        sim0 = time.perf_counter()
        results = _simulate_all(pool, specs, cfg_path, trajectory, duration, out, progress)
        simulate_wall = time.perf_counter() - sim0
        figures, note = _figures(pool, out, results, short, readme_figure)
    result = PaperResult(out, results, trajectory, duration, simulate_wall, 0.0, figures, note,
                         paper_published.load_published(published))
    result.total_wall_s = time.perf_counter() - wall0
    _write_json(result)
    (out / "report.md").write_text(render_report(result, reading), encoding="utf-8")
    return result


def run_trajectory(spec: PaperRun, trajectory: Mapping[str, Any]) -> dict[str, Any]:
    """The line of the report with this run's speed profile (`accel` [m/s²])."""
    return {**trajectory, "accel": spec.accel_m_s2}


def _simulate_all(pool: concurrent.futures.Executor, specs: Sequence[PaperRun], cfg_path: str,
                  trajectory: Mapping[str, Any], duration: float, out: Path,
                  progress: Callable[[str], None] | None) -> list[RunResult]:
    say = progress or (lambda _msg: None)
    done: dict[str, tuple[dict[str, Any], RunLog]] = {}
    futures = {
        pool.submit(_simulate_one, cfg_path, spec.overrides(), run_trajectory(spec, trajectory), duration,
                    str(out / "runs" / f"{spec.name}.csv")): spec
        for spec in specs
    }
    for fut in concurrent.futures.as_completed(futures):
        spec = futures[fut]
        done[spec.name] = fut.result()
        say(f"{spec.name}: simulated in {done[spec.name][0]['wall_time_s']:.1f} s")
    return [
        RunResult(spec, out / "runs" / f"{spec.name}.csv", done[spec.name][0], done[spec.name][1],
                  run_metrics(done[spec.name][1], spec.believed_geometry()))
        for spec in specs
    ]


def _figures(pool: concurrent.futures.Executor, out: Path, results: Sequence[RunResult], short: bool,
             readme_figure: str | Path | None) -> tuple[list[Path], str]:
    """Draw the figures on the pool (one figure per worker); ([], why) without matplotlib."""
    if importlib.util.find_spec("matplotlib") is None:
        return [], "figures skipped: matplotlib is not installed (pip install 'wmr-drive[plot]')"
    from wmr_drive.tools.plot import Series, layout_figure, trajectory_figure

    equal = [r for r in results if r.spec.group == "equal"]
    colors = {"conventional": "C0", "position_orientation": "C1", "proposed": "C3"}
    styles = {"worn": "--", "worn_c1": "-", "worn_exact": ":"}
    worn = [r for r in results if r.spec.group in styles]  # the right wheel worn (Fig. 9)
    s8 = [Series(r.spec.name, r.log, r.spec.believed_geometry()) for r in equal]
    s9 = [Series(f"{r.spec.name} (truth)", r.log, r.spec.true_geometry(), colors[r.spec.controller],
                 styles[r.spec.group]) for r in worn]
    line = "1 m diagonal (short)" if short else "(0, 0) → (10, 10) at 0.1 m/s"
    zoom = 0.3 if short else 1.0
    jobs = [
        pool.submit(layout_figure, s8, out / "fig8.png", log_time=True,
                    title=f"Fig. 8 layout: equal radii, {line}, start (0, 0, 0)"),
        pool.submit(layout_figure, s9, out / "fig9.png", pose="truth", log_time=True,
                    title=f"Fig. 9 layout: right wheel worn to 0.09 m, ground truth, {line}\n"
                          "dashed: C1 = 1, solid: C1 = 0.818, dotted: C1 = 9/11"),
        pool.submit(trajectory_figure, s8, out / "diagonal.png", zoom_m=zoom,
                    title=f"Paper line {line}: controllers (odometry = truth here) over the reference"),
    ]
    if readme_figure is not None:
        Path(readme_figure).parent.mkdir(parents=True, exist_ok=True)
        jobs.append(pool.submit(trajectory_figure, s8, Path(readme_figure), zoom_m=zoom, dpi=70,
                                title=f"Paper line {line}: the controllers over the reference"))
    return [job.result() for job in jobs], ""


def _write_json(result: PaperResult) -> None:
    data = {
        "trajectory": result.trajectory,
        "published": result.published.source,
        "duration_s": result.duration_s,
        "simulate_wall_s": round(result.simulate_wall_s, 3),
        "total_wall_s": round(result.total_wall_s, 3),
        "definitions": {
            "settle_distance_tolerance_m": SETTLE_DISTANCE_M,
            "settle_heading_tolerance_rad": SETTLE_HEADING_RAD,
            "convergence_distance_threshold_m": CONVERGENCE_DISTANCE_M,
        },
        "runs": [
            {
                "name": r.spec.name, "label": r.spec.label, "group": r.spec.group,
                "csv": str(r.csv_path.relative_to(result.out_dir)),
                "overrides": r.spec.overrides(),
                "trajectory": run_trajectory(r.spec, result.trajectory),
                "believed_geometry": dataclasses.asdict(r.spec.believed_geometry()),
                "metrics": dataclasses.asdict(r.metrics),
                "summary": r.summary,
            }
            for r in result.runs
        ],
        "figures": [str(p) for p in result.figures],
    }
    (result.out_dir / "report.json").write_text(json.dumps(data, indent=2), encoding="utf-8")


# ---------------------------------------------------------------------------- CLI
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="output directory (report.md, report.json, runs/, PNGs)")
    parser.add_argument("--duration", type=float, help="robot time per run [s] (default 150, or 15 with --short)")
    parser.add_argument("--short", action="store_true", help="a 1 m diagonal for 15 s instead of the 14.1 m line")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--config", help=f"base config (default {DEFAULT_CONFIG})")
    parser.add_argument("--readme-figure", help="also write the small trajectories PNG here")
    parser.add_argument("--published",
                        help="another file of the paper's transcribed values, laid out as the default "
                             f"(default: wmr_drive/tools/paper/{paper_published.PACKAGE_TABLES}, package data)")


def run(args: argparse.Namespace) -> int:
    """Reproduce and report; 0 on success (ConfigError propagates to the CLI: exit 2)."""
    if args.duration is not None and not args.duration > 0:
        print("wmr-drive paper: --duration: expected seconds > 0", file=sys.stderr)
        return 2
    result = reproduce(args.out, short=args.short, duration_s=args.duration, jobs=args.jobs,
                       config_path=args.config, readme_figure=args.readme_figure, published=args.published,
                       progress=lambda msg: print(msg, file=sys.stderr, flush=True))
    if result.figure_note:
        print(result.figure_note, file=sys.stderr)
    print(f"{result.out_dir / 'report.md'}: {len(result.runs)} runs, simulation {result.simulate_wall_s:.1f} s, "
          f"total {result.total_wall_s:.1f} s")
    return 0
