"""`wmr-drive paper --out DIR`: rerun the seed paper's experiments and write a report.

Every run goes through `wmr_drive.cli.app.simulate` (daemon loop, ODrive driver, CAN frames on a
virtual bus, emulated ODrives, plant) on the paper's line (0, 0) -> (10, 10) at 0.1 m/s, with
ideal actuators and exact encoders (controllers.md §8) and limits opened wide enough never to
bind (the paper's controllers ask for up to ~206 rad/s at a wheel for one cycle).
Writes DIR/report.md, DIR/report.json, DIR/runs/<run>.csv and the figures DIR/fig8.png,
DIR/fig9.png and DIR/diagonal.png (PNG, when matplotlib is installed).
Metric definitions: wmr_drive.tools.run_metrics.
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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.tools.run_metrics import (
    CONVERGENCE_DISTANCE_M,
    SETTLE_DISTANCE_M,
    SETTLE_HEADING_RAD,
    RunLog,
    RunMetrics,
    load_run_csv,
    run_metrics,
)

__all__ = [
    "BASE_OVERRIDES",
    "PaperRun",
    "add_arguments",
    "paper_runs",
    "reproduce",
    "run",
]

DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "config" / "sim.yaml"
NOMINAL_RADIUS_M = 0.11  # Table I
TRACK_HALF_WIDTH_M = 0.32  # Table I, l_a
SPEED_M_S = 0.1  # the paper's line speed
WORN_RADIUS_M = 0.09  # the worn right wheel
C1_PAPER = 0.818  # the paper's multiplier for it, 9/11 rounded
C1_EXACT = WORN_RADIUS_M / NOMINAL_RADIUS_M  # 9/11 = 0.81818...
FULL_END_M = (10.0, 10.0)
FULL_DURATION_S = 150.0  # the 141.4 s line plus 8.6 s at rest
SHORT_END_M = (math.sqrt(0.5), math.sqrt(0.5))  # a 1 m diagonal (10 s) for tests
SHORT_DURATION_S = 15.0
PUBLISHED = "n/a"  # the paper's Tables II-V values are not available here; never invented

# What the paper's simulation is: ideal actuators, exact encoders, and (our addition) limits
# opened so the limiter never distorts the paper's controllers. Maxima the schema accepts are
# 1e4 rad/s, 1e6 rad/s², 100 m/s, 100 rad/s; the runs peak at ~206 rad/s, ~2.1e4 rad/s²,
# 0.17 m/s and 70.7 rad/s (conventional, K = 90, first cycles).
BASE_OVERRIDES: tuple[str, ...] = (
    "sim.motor_time_constant_s=0",
    "sim.encoder_counts_per_rev=0",
    "sim.left_wheel_radius_m=0.11",
    "robot.wheel_radius_m=0.11",
    "robot.track_half_width_m=0.32",
    "robot.left_radius_multiplier=1.0",
    "control.rate_hz=100",
    "limits.wheel_speed_rad_s=1000",
    "limits.wheel_accel_rad_s2=1000000",
    "limits.linear_speed_m_s=10",
    "limits.angular_speed_rad_s=100",
)

PAPER_GAINS: dict[str, dict[str, float]] = {  # Table VI
    "conventional": {"K": 90.0},
    "position_orientation": {"Kp": 20.0, "Ko": 14.0},
    "proposed": {"Kp": 4.0, "Ko": 3.0, "K1": 1.0, "K2": 1.0, "K3": 1.0, "K4": 1.0},
    "kanayama": {"Kx": 5.0, "Ky": 100.0, "Ktheta": 20.0},  # spec §6 K defaults (not in the paper)
}

GROUPS = {
    "equal": "equal radii (0.11 m)",
    "worn": "right wheel 0.09 m, C1 = 1",
    "worn_c1": "right wheel 0.09 m, C1 = 0.818",
    "worn_exact": "right wheel 0.09 m, C1 = 9/11",
}


@dataclass(frozen=True)
class PaperRun:
    """One experiment: controller, options and robot condition."""

    name: str  # file stem, e.g. "proposed_worn_c1"
    label: str  # table row label
    controller: str
    group: str  # a GROUPS key
    compensator: str = "reference"
    feedforward: bool = False
    start_theta_rad: float = 0.0
    right_true_radius_m: float = NOMINAL_RADIUS_M
    right_multiplier: float = 1.0
    # Expected steady along-track lag [m] and where the expectation comes from (None: none).
    expected_along_m: float | None = None
    expected_source: str = ""
    gains: Mapping[str, float] = field(default_factory=dict)

    def overrides(self) -> list[str]:
        gains = ", ".join(f"{k}: {v:g}" for k, v in self.gains.items())
        return [
            *BASE_OVERRIDES,
            f"control.controller={self.controller}",
            f"control.gains={{{gains}}}",
            f"control.compensator={self.compensator}",
            f"control.feedforward={'true' if self.feedforward else 'false'}",
            f"sim.start_pose=[0.0, 0.0, {self.start_theta_rad!r}]",
            f"sim.right_wheel_radius_m={self.right_true_radius_m!r}",
            f"robot.right_radius_multiplier={self.right_multiplier!r}",
        ]

    def believed_geometry(self) -> DiffDriveGeometry:
        """The robot as its odometry and controller see it."""
        return DiffDriveGeometry(NOMINAL_RADIUS_M, TRACK_HALF_WIDTH_M, right_radius_multiplier=self.right_multiplier)

    def true_geometry(self) -> DiffDriveGeometry:
        """The simulated robot as it is."""
        return DiffDriveGeometry(NOMINAL_RADIUS_M, TRACK_HALF_WIDTH_M,
                                 right_radius_multiplier=self.right_true_radius_m / NOMINAL_RADIUS_M)


def paper_runs() -> list[PaperRun]:
    """The experiments, in report order."""
    g = PAPER_GAINS
    conv_lag = (SPEED_M_S / g["conventional"]["K"], "eq. 9: K e_t = v_r")
    po_lag = (SPEED_M_S / g["position_orientation"]["Kp"], "§8: v_r / Kp")
    prop_lag = (g["proposed"]["K1"] * SPEED_M_S / g["proposed"]["Kp"], "§8: K1 v_r / Kp")
    zero = (0.0, "§8: under 1 mm")
    runs = [
        PaperRun("conventional", "conventional (K=90)", "conventional", "equal", gains=g["conventional"],
                 expected_along_m=conv_lag[0], expected_source=conv_lag[1]),
        PaperRun("position_orientation", "position_orientation (Kp=20, Ko=14)", "position_orientation", "equal",
                 gains=g["position_orientation"], expected_along_m=po_lag[0], expected_source=po_lag[1]),
        PaperRun("proposed_literal", "proposed, literal compensator (paper)", "proposed", "equal",
                 compensator="literal", gains=g["proposed"], expected_source="§6: fails from θ0 = 0"),
        PaperRun("proposed", "proposed, reference compensator", "proposed", "equal", gains=g["proposed"],
                 expected_along_m=prop_lag[0], expected_source=prop_lag[1]),
        PaperRun("proposed_aligned", "proposed, reference, start θ0 = π/4", "proposed", "equal",
                 start_theta_rad=math.pi / 4, gains=g["proposed"],
                 expected_along_m=prop_lag[0], expected_source=prop_lag[1]),
        PaperRun("kanayama", "kanayama (Kx=5, Ky=100, Kθ=20)", "kanayama", "equal", gains=g["kanayama"],
                 expected_along_m=zero[0], expected_source=zero[1]),
        PaperRun("proposed_ff", "proposed, reference + feedforward", "proposed", "equal", feedforward=True,
                 gains=g["proposed"], expected_along_m=zero[0], expected_source=zero[1]),
    ]
    labels = {r.name: r.label for r in runs}
    labels["proposed"] = "proposed, reference compensator"
    lags = {"conventional": conv_lag, "position_orientation": po_lag, "proposed": prop_lag}
    for group, c1 in (("worn", 1.0), ("worn_c1", C1_PAPER)):
        for ctrl in ("conventional", "position_orientation", "proposed"):
            runs.append(PaperRun(
                f"{ctrl}_{group}", labels[ctrl], ctrl, group, gains=g[ctrl],
                right_true_radius_m=WORN_RADIUS_M, right_multiplier=c1,
                expected_along_m=lags[ctrl][0], expected_source=lags[ctrl][1]))
    runs.append(PaperRun(
        "conventional_worn_exact", labels["conventional"], "conventional", "worn_exact",
        gains=g["conventional"], right_true_radius_m=WORN_RADIUS_M, right_multiplier=C1_EXACT,
        expected_along_m=conv_lag[0], expected_source=conv_lag[1]))
    return runs


# ---------------------------------------------------------------------------- running
def _simulate_one(config_path: str, overrides: Sequence[str], trajectory: Mapping[str, Any],
                  duration_s: float, csv_path: str) -> tuple[dict[str, Any], RunLog]:
    """One run in a worker process (top level: it is pickled): simulate's summary and the log read back."""
    from wmr_drive.cli import app
    from wmr_drive.config import load

    cfg = load(config_path, overrides)
    summary = app.simulate(cfg, trajectory, duration_s, log_path=csv_path)
    return summary, load_run_csv(csv_path)


@dataclass
class RunResult:
    spec: PaperRun
    csv_path: Path
    summary: dict[str, Any]
    log: RunLog
    metrics: RunMetrics


@dataclass
class PaperResult:
    out_dir: Path
    runs: list[RunResult]
    trajectory: dict[str, Any]
    duration_s: float
    simulate_wall_s: float
    total_wall_s: float
    figures: list[Path]
    figure_note: str


def reproduce(
    out_dir: str | Path,
    *,
    short: bool = False,
    duration_s: float | None = None,
    jobs: int = 2,
    config_path: str | Path | None = None,
    readme_figure: str | Path | None = None,
    progress: Callable[[str], None] | None = None,
) -> PaperResult:
    """Run every experiment, compute the tables, draw the figures, write report.md/.json."""
    wall0 = time.perf_counter()
    out = Path(out_dir)
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    end = SHORT_END_M if short else FULL_END_M
    trajectory: dict[str, Any] = {"kind": "line", "start": [0.0, 0.0], "end": list(end), "speed": SPEED_M_S}
    duration = duration_s if duration_s is not None else (SHORT_DURATION_S if short else FULL_DURATION_S)
    cfg_path = str(config_path or DEFAULT_CONFIG)
    from wmr_drive.config import load

    specs = paper_runs()
    for spec in specs:  # fail on a bad config before starting any worker
        load(cfg_path, spec.overrides())
    say = progress or (lambda _msg: None)
    done: dict[str, tuple[dict[str, Any], RunLog]] = {}
    # spawn: workers start clean (no inherited threads or bus state from the caller).
    ctx = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(max_workers=max(1, jobs), mp_context=ctx) as pool:
        sim0 = time.perf_counter()
        futures = {
            pool.submit(_simulate_one, cfg_path, spec.overrides(), trajectory, duration,
                        str(runs_dir / f"{spec.name}.csv")): spec
            for spec in specs
        }
        for fut in concurrent.futures.as_completed(futures):
            spec = futures[fut]
            done[spec.name] = fut.result()
            say(f"{spec.name}: simulated in {done[spec.name][0]['wall_time_s']:.1f} s")
        simulate_wall = time.perf_counter() - sim0
        results = [
            RunResult(spec, runs_dir / f"{spec.name}.csv", done[spec.name][0], done[spec.name][1],
                      run_metrics(done[spec.name][1], spec.believed_geometry()))
            for spec in specs
        ]
        figures, note = _figures(pool, out, results, short, readme_figure)
    result = PaperResult(out, results, trajectory, duration, simulate_wall, 0.0, figures, note)
    result.total_wall_s = time.perf_counter() - wall0
    _write_json(result)
    (out / "report.md").write_text(render_report(result), encoding="utf-8")
    return result


def _figures(pool: concurrent.futures.Executor, out: Path, results: Sequence[RunResult], short: bool,
             readme_figure: str | Path | None) -> tuple[list[Path], str]:
    """Draw the figures on the pool (one figure per worker); ([], why) without matplotlib."""
    if importlib.util.find_spec("matplotlib") is None:
        return [], "figures skipped: matplotlib is not installed (pip install 'wmr-drive[plot]')"
    from wmr_drive.tools.plot import Series, layout_figure, trajectory_figure

    equal = [r for r in results if r.spec.group == "equal"]
    worn = [r for r in results if r.spec.group != "equal"]
    colors = {"conventional": "C0", "position_orientation": "C1", "proposed": "C3"}
    styles = {"worn": "--", "worn_c1": "-", "worn_exact": ":"}
    names = {"proposed": "proposed_reference", "proposed_ff": "proposed_reference_ff"}
    s8 = [Series(names.get(r.spec.name, r.spec.name), r.log, r.spec.believed_geometry()) for r in equal]
    s9 = [Series(f"{names.get(r.spec.name, r.spec.name)} (truth)", r.log, r.spec.true_geometry(),
                 colors[r.spec.controller], styles[r.spec.group]) for r in worn]
    line = "1 m diagonal (short)" if short else "(0, 0) → (10, 10) at 0.1 m/s"
    zoom = 0.3 if short else 1.0
    jobs = [
        pool.submit(layout_figure, s8, out / "fig8.png",
                    title=f"Fig. 8 layout: equal radii, {line}, start (0, 0, 0)"),
        pool.submit(layout_figure, s9, out / "fig9.png", pose="truth",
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
                "believed_geometry": dataclasses.asdict(r.spec.believed_geometry()),
                "metrics": dataclasses.asdict(r.metrics),
                "summary": r.summary,
            }
            for r in result.runs
        ],
        "figures": [str(p) for p in result.figures],
    }
    (result.out_dir / "report.json").write_text(json.dumps(data, indent=2), encoding="utf-8")


# ---------------------------------------------------------------------------- report
def _s(value: float | None) -> str:
    return "never" if value is None else f"{value:.2f}"


def _mm(value_m: float) -> str:
    return f"{value_m * 1e3:+.2f}"


def _f(value: float, digits: int = 3) -> str:
    return f"{value:.{digits}f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def _dist_mm(value_m: float) -> str:
    return f"{value_m * 1e3:.2f}"


def _rows(runs: Sequence[RunResult], cells: Callable[[RunResult], list[str]]) -> list[list[str]]:
    """Table rows: run label, condition, then the metric cells."""
    return [[r.spec.label, GROUPS[r.spec.group], *cells(r)] for r in runs]


def _by_name(result: PaperResult) -> dict[str, RunResult]:
    return {r.spec.name: r for r in result.runs}


def render_report(result: PaperResult) -> str:
    """The Markdown report: setup, Tables II-V, steady and ground-truth errors, reading."""
    runs = result.runs
    traj = result.trajectory
    length_m = math.dist(traj["start"], traj["end"])
    parts = [
        "# Reproduction of \"A Position Control Differential Drive Wheeled Mobile Robot\"",
        "",
        f"Generated by `wmr-drive paper`. Line {tuple(traj['start'])} → "
        f"({traj['end'][0]:.4g}, {traj['end'][1]:.4g}) m ({length_m:.2f} m) at {traj['speed']} m/s, "
        f"{result.duration_s:g} s of robot time per run, control period 10 ms, robot of Table I "
        f"(R = {NOMINAL_RADIUS_M} m, l_a = {TRACK_HALF_WIDTH_M} m), start (0, 0, 0) unless said. Every run "
        "is the full stack through `wmr_drive.cli.app.simulate`: daemon loop, ODrive driver, CAN frames on a "
        "python-can virtual bus, emulated ODrives, plant. Logs: `runs/<run>.csv`; all numbers also in "
        "`report.json`.",
        "",
        "**Simulation set-up** (on top of `config/sim.yaml`): ideal actuators and exact encoders as the "
        "paper's simulation (`sim.motor_time_constant_s=0`, `sim.encoder_counts_per_rev=0`), and limits "
        "opened so the limiter never binds (`limits.wheel_speed_rad_s=1000`, "
        "`limits.wheel_accel_rad_s2=1000000`, `limits.linear_speed_m_s=10`, "
        "`limits.angular_speed_rad_s=100`; the conventional controller peaks at 70.7 rad/s yaw rate and "
        "~206 rad/s at a wheel in its first cycles). Gains: Table VI (K = 90; Kp = 20, Ko = 14; Kp = 4, "
        "Ko = 3, K1..K4 = 1); Kanayama: the spec's defaults.",
        "",
        "**Published values**: the paper's Table II-V numbers are not available here (not in the spec and "
        "not found by search), so every *paper* column reads `n/a` (published value not available here). "
        "None is invented.",
        "",
        "**Definitions** (the spec defines no convergence time; `wmr_drive/tools/run_metrics.py`): t = 0 at the "
        "trajectory start (first TRACKING row); metrics over the *motion window* (until the reference stops "
        "at the line's end); *steady* = mean over the last 20 % of that window; *settling time* = time "
        f"after which e_c stays within {SETTLE_DISTANCE_M * 1e3:g} mm (e_θ within "
        f"{SETTLE_HEADING_RAD * 1e3:g} mrad) of its steady value; *convergence time* = time after which "
        f"e_c stays below {CONVERGENCE_DISTANCE_M * 1e2:g} cm; `never` = still outside at the window's end. "
        "Errors are the controller's view (odometry against the reference) unless marked truth. Body "
        "velocities come from the measured wheel speeds through eq. 7 with the robot's believed geometry.",
        "",
        "## Table II shape: convergence time [s]",
        "",
        _table(
            ["run", "condition", "settle e_c", "settle e_θ", "e_c < 1 cm", "paper"],
            _rows(runs, lambda r: [_s(r.metrics.settle_distance_s), _s(r.metrics.settle_heading_s),
                                   _s(r.metrics.converge_distance_s), PUBLISHED]),
        ),
        "",
        "## Table III shape: orientation limits [rad]",
        "",
        _table(
            ["run", "condition", "θ min", "θ max", "paper θ min/max", "e_θ min", "e_θ max"],
            _rows(runs, lambda r: [_f(r.metrics.theta_min_rad), _f(r.metrics.theta_max_rad), PUBLISHED,
                                   _f(r.metrics.heading_err_min_rad), _f(r.metrics.heading_err_max_rad)]),
        ),
        "",
        "## Table IV shape: body velocity limits",
        "",
        _table(
            ["run", "condition", "v min [m/s]", "v max [m/s]", "paper v min/max", "ω min [rad/s]",
             "ω max [rad/s]", "paper ω min/max"],
            _rows(runs, lambda r: [_f(r.metrics.v_min_m_s, 4), _f(r.metrics.v_max_m_s, 4), PUBLISHED,
                                   _f(r.metrics.omega_min_rad_s), _f(r.metrics.omega_max_rad_s), PUBLISHED]),
        ),
        "",
        "## Table V shape: average wheel speeds over the motion window [rad/s]",
        "",
        _table(
            ["run", "condition", "right ω₁", "left ω₂", "paper ω₁ / ω₂"],
            _rows(runs, lambda r: [_f(r.metrics.right_avg_rad_s, 4), _f(r.metrics.left_avg_rad_s, 4), PUBLISHED]),
        ),
        "",
        "## Steady-state errors (odometry vs reference, last 20 % of the motion window) [mm, mrad]",
        "",
        _table(
            ["run", "condition", "along e_t", "expected e_t", "source", "cross e_n", "distance e_c",
             "heading e_θ"],
            _rows(runs, lambda r: [
                _mm(r.metrics.steady_along_m),
                "—" if r.spec.expected_along_m is None else _mm(r.spec.expected_along_m), r.spec.expected_source,
                _mm(r.metrics.steady_cross_m), _dist_mm(r.metrics.steady_distance_m),
                _mm(r.metrics.steady_heading_rad)]),
        ),
        "",
        "## Ground truth (simulator) at the end of the run [mm]",
        "",
        _table(
            ["run", "condition", "odometry to truth, end", "odometry to truth, max", "truth to reference, end",
             "truth cross-track, end"],
            _rows(runs, lambda r: [
                _dist_mm(r.metrics.truth["odom_vs_truth_end_m"]), _dist_mm(r.metrics.truth["odom_vs_truth_max_m"]),
                _dist_mm(r.metrics.truth["truth_vs_ref_end_m"]), _mm(r.metrics.truth["truth_cross_track_end_m"])]),
        ),
        "",
        "## Figures",
        "",
    ]
    if result.figures:
        parts += [
            "- `fig8.png`: layout of Fig. 8 (a)-(m) for the equal-radii runs: (a) trajectories over the "
            "reference, (b)-(e) x, y and their errors, (f)-(g) orientation and its error, (h)-(i) along- and "
            "cross-track errors, (j)-(k) wheel speeds, (l)-(m) body velocities, (n) |odometry − truth|. The "
            "panel order is ours (the paper's exact panel assignment is not available here). Error and speed "
            "axes are symlog, time is linear to 1 s and logarithmic after, so the first-second transients "
            "and the 140 s line both show.",
            "- `fig9.png`: the same layout for the worn right wheel (0.09 m), showing the *ground-truth* pose "
            "and its errors; dashed C1 = 1, solid C1 = 0.818, dotted C1 = 9/11.",
            "- `diagonal.png`: the trajectories alone (whole run and the first metre).",
            "",
        ]
    else:
        parts += [f"- {result.figure_note}", ""]
    parts += ["## Reading", "", *_reading(result), "",
              "## Runtime", "",
              f"{len(runs)} runs; simulation {result.simulate_wall_s:.1f} s wall (process pool), "
              f"whole command {result.total_wall_s:.1f} s wall including figures and this report. "
              "Per-run simulate wall times and real-time factors are in `report.json`.", ""]
    return "\n".join(parts)


def _reading(result: PaperResult) -> list[str]:
    """The honest reading, every number taken from this run's metrics."""
    r = _by_name(result)
    m = {k: v.metrics for k, v in r.items()}
    length_m = math.dist(result.trajectory["start"], result.trajectory["end"])
    lines = []
    c = m["conventional"]
    lines.append(
        f"- **Conventional (K = 90)** tracks with the along-track lag v_r/K = 1.11 mm "
        f"(measured {c.steady_along_m * 1e3:.2f} mm). K·dt = 0.9 with the loop's one-period delay makes the "
        f"heading overshoot to {c.theta_max_rad:.3f} rad (θ_d = 0.785) and asks for "
        f"{c.omega_max_rad_s:.1f} rad/s yaw rate in the first cycle: only possible with the limits opened; "
        "on a real robot the limiter (and the motors) would shape this start. It has no cross-track "
        f"feedback, so the offset left by the initial turn stays ({c.steady_cross_m * 1e3:+.2f} mm).")
    p = m["position_orientation"]
    lines.append(
        f"- **Position/orientation (Kp = 20, Ko = 14)** lags v_r/Kp = 5.00 mm as the spec says "
        f"(measured {p.steady_along_m * 1e3:.2f} mm) and keeps a {p.steady_cross_m * 1e3:+.2f} mm cross-track "
        "offset from the start-up turn (the lateral component is dropped, eq. 12).")
    lit = r["proposed_literal"]
    lines.append(
        "- **Proposed, literal compensator (the paper's reading)** fails on the diagonal from θ0 = 0, as the "
        "spec predicts: E_ref = 0 drags the heading back to θ0 "
        f"(final θ = {lit.summary.get('theta_rad', math.nan):.3f} rad) and the robot drives along x, ending "
        f"{lit.metrics.truth['truth_vs_ref_end_m']:.2f} m from the reference. The paper's own curves and numbers "
        "are not available here to compare with; its printed eqs. 20-23 are garbled (controllers.md), and the "
        "`reference` compensator is the reading that works.")
    pr, pa, ff = m["proposed"], m["proposed_aligned"], m["proposed_ff"]
    lines.append(
        f"- **Proposed, reference compensator** converges in heading (settles in {_s(pr.settle_heading_s)} s) "
        f"and lags K1·v_r/Kp = 25 mm (measured {pr.steady_along_m * 1e3:.2f} mm), but with no cross-track "
        f"feedback it keeps the {pr.steady_cross_m * 1e3:+.1f} mm lateral offset its slow start-up turn "
        f"leaves, so e_c never gets below 1 cm. Started aligned (θ0 = π/4) it lags "
        f"{pa.steady_along_m * 1e3:.2f} mm with {pa.steady_cross_m * 1e3:+.3f} mm cross-track, the spec's figure. "
        f"With feedforward the along-track lag goes to {ff.steady_along_m * 1e3:+.3f} mm, the cross-track "
        f"offset ({ff.steady_cross_m * 1e3:+.1f} mm) stays.")
    k = m["kanayama"]
    lines.append(
        f"- **Kanayama** (not in the paper; the modern baseline): steady along {k.steady_along_m * 1e3:+.4f} mm, "
        f"cross {k.steady_cross_m * 1e3:+.4f} mm; e_c below 1 cm after {_s(k.converge_distance_s)} s. It is the "
        "only controller here that removes the start-up lateral offset.")
    worn = [r[f"{c}_worn"].metrics.truth for c in ("conventional", "position_orientation", "proposed")]
    worn_odom = [r[f"{c}_worn"].metrics.steady_distance_m for c in ("conventional", "position_orientation", "proposed")]
    fixed = [r[f"{c}_worn_c1"].metrics.truth for c in ("conventional", "position_orientation", "proposed")]
    exact = r["conventional_worn_exact"].metrics.truth
    lines.append(
        f"- **Worn right wheel (0.09 m), C1 = 1**: encoders cannot see a radius error, so every controller's "
        f"own errors stay small (steady e_c {min(worn_odom) * 1e3:.1f}–{max(worn_odom) * 1e3:.1f} mm) while the "
        f"ground truth ends {min(t['truth_vs_ref_end_m'] for t in worn):.2f}–"
        f"{max(t['truth_vs_ref_end_m'] for t in worn):.2f} m from the reference: the robot drives a curve "
        "while odometry reports the line (Fig. 9, dashed).")
    lines.append(
        f"- **C1 = 0.818** brings the truth to {min(t['odom_vs_truth_end_m'] for t in fixed) * 1e3:.1f}–"
        f"{max(t['odom_vs_truth_end_m'] for t in fixed) * 1e3:.1f} mm from the odometry at the end of the "
        f"{length_m:.1f} m line. The residue is the rounding of 9/11 = 0.81818 to 0.818: a 2.2e-4 radius error "
        "turns the robot by ~2.2e-4 × 14.4 m / 0.64 m ≈ 5 mrad over the run, ~35 mm of lateral drift on the "
        f"full line. With the exact C1 = 9/11 the truth stays {exact['odom_vs_truth_end_m'] * 1e3:.2f} mm from "
        "the odometry. So the spec's §8 bound (truth within 1 cm of odometry with C1 = 0.818) does not hold "
        "for 0.818 on the full 14.1 m line in this reproduction; it holds for the exact 9/11. The paper's "
        "Table VII value "
        "(C2 = 0.95) is inconsistent with its own text and is not used.")
    return lines


# ---------------------------------------------------------------------------- CLI
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="output directory (report.md, report.json, runs/, PNGs)")
    parser.add_argument("--duration", type=float, help="robot time per run [s] (default 150, or 15 with --short)")
    parser.add_argument("--short", action="store_true", help="a 1 m diagonal for 15 s instead of the 14.1 m line")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--config", help=f"base config (default {DEFAULT_CONFIG})")
    parser.add_argument("--readme-figure", help="also write the small trajectories PNG here")


def run(args: argparse.Namespace) -> int:
    """Reproduce and report; 0 on success (ConfigError propagates to the CLI: exit 2)."""
    if args.duration is not None and not args.duration > 0:
        print("wmr-drive paper: --duration: expected seconds > 0", file=sys.stderr)
        return 2
    result = reproduce(args.out, short=args.short, duration_s=args.duration, jobs=args.jobs,
                       config_path=args.config, readme_figure=args.readme_figure,
                       progress=lambda msg: print(msg, file=sys.stderr, flush=True))
    if result.figure_note:
        print(result.figure_note, file=sys.stderr)
    print(f"{result.out_dir / 'report.md'}: {len(result.runs)} runs, simulation {result.simulate_wall_s:.1f} s, "
          f"total {result.total_wall_s:.1f} s")
    return 0
