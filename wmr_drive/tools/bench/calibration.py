"""`wmr-drive bench --calibration`: the issue-14 acceptance benchmark, scenario x seed in lock-step.

Each run is a fresh lock-step simulation (wmr_drive.tools.lockstep) of config/sim.yaml with the
scenario's overrides and `sim.seed` = the seed: the truth's slip noise and the fixes' noise,
jitter and outliers differ per seed. The estimates come from the daemon's own per-cycle sample
(`CycleSample.localization`), the truth from the simulated plant. Figures per seed, then median,
p90 and max over the seeds, and each acceptance check (calibration_scenarios) passed or not.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from wmr_drive.config import Config, load
from wmr_drive.tools.bench.calibration_metrics import (
    Trace,
    controller_cross_track_m,
    cross_track_m,
    estimate_cross_error_m,
    percentile,
    relative_errors,
    rms,
    settle_time_s,
    shift_figures,
    value_at,
    window_stats,
)
from wmr_drive.tools.bench.calibration_scenarios import BASE, FIGURE8_LOOP_S, SCENARIOS, Scenario
from wmr_drive.tools.lockstep import LockstepSession

REPO = Path(__file__).resolve().parents[3]
SIM_CONFIG = REPO / "config" / "sim.yaml"
SETTLE_S = 2.0  # simulated after the trajectory ends
Progress = Callable[[str], None]


def scenario_config(s: Scenario, seed: int) -> Config:
    return load(SIM_CONFIG, [*BASE, *s.overrides, f"sim.seed={seed}"])


def truth_of(cfg: Config) -> tuple[float, float, float]:
    """The simulated (C_r, C_l, l_a) relative to the believed nominal radius."""
    from wmr_drive.tools.calibrate.runs import simulated_truth

    t = simulated_truth(cfg)
    return (t.right_radius_multiplier, t.left_radius_multiplier, t.track_half_width_m)


def _fix_frame(cfg: Config) -> Callable[[float, float, float], tuple[float, float]]:
    """(t, true x, true y) -> the true position in the frame the fixes report at t (frame_shift)."""
    fixes = None if cfg.sim is None else cfg.sim.pose_fixes
    shift = None if fixes is None else fixes.frame_shift
    if shift is None:
        return lambda _t, x, y: (x, y)
    c, s = math.cos(shift.theta_rad), math.sin(shift.theta_rad)
    return lambda t, x, y: (x, y) if t < shift.at_s else (c * x - s * y + shift.x_m, s * x + c * y + shift.y_m)


def record_run(cfg: Config, trajectory: dict[str, Any]) -> Trace:
    """Run `trajectory` to its end (+ SETTLE_S) and record every cycle."""
    trace = Trace()
    configured = (cfg.robot.right_radius_multiplier, cfg.robot.left_radius_multiplier,
                  cfg.robot.track_half_width_m, math.nan)
    in_fix_frame = _fix_frame(cfg)
    radius_m = cfg.robot.wheel_radius_m
    with LockstepSession(cfg) as session:
        core = session.core

        def on_cycle(t_s: float) -> None:
            sample = session.sample
            if sample is None:
                return
            x, y, _ = session.truth
            x, y = in_fix_frame(t_s, x, y)
            loc = sample.localization
            est = configured if loc is None else (loc.right_radius_multiplier, loc.left_radius_multiplier,
                                                  loc.track_half_width_m, loc.track_half_width_sigma_m)
            c_r, c_l = configured[:2] if loc is None else (loc.applied_right_radius_multiplier,
                                                           loc.applied_left_radius_multiplier)
            trace.cmd_v_m_s.append(0.5 * radius_m * (c_r * sample.right_cmd_rad_s + c_l * sample.left_cmd_rad_s))
            trace.ref_theta_rad.append(sample.theta_ref_rad)
            trace.ref_v_m_s.append(sample.v_ref_m_s)
            progress = core.trajectory_progress()
            trace.t_s.append(t_s)
            trace.true_x_m.append(x)
            trace.true_y_m.append(y)
            trace.ref_x_m.append(sample.x_ref_m)
            trace.ref_y_m.append(sample.y_ref_m)
            trace.est_x_m.append(sample.x_m)
            trace.est_y_m.append(sample.y_m)
            trace.c_r.append(est[0])
            trace.c_l.append(est[1])
            trace.l_a_m.append(est[2])
            trace.l_a_sigma_m.append(est[3])
            trace.moving.append(progress is not None and progress[1] < 1.0)
            trace.final = loc

        session.run_trajectory(trajectory, settle_s=SETTLE_S, on_cycle=on_cycle)
    return trace


def run_figures(s: Scenario, cfg: Config, trace: Trace) -> dict[str, float]:
    """One run's figures (fractions for parameters, metres, seconds)."""
    c_r_true, c_l_true, l_a_true = truth_of(cfg)
    t = trace.t_s
    err_r, err_l = relative_errors(trace.c_r, c_r_true), relative_errors(trace.c_l, c_l_true)
    err_a = relative_errors(trace.l_a_m, l_a_true)
    worn = err_r if s.worn == "right" else err_l
    cross = cross_track_m(trace, s.line)
    end_s = max((tt for tt, moving in zip(t, trace.moving, strict=True) if moving), default=t[-1])
    cross_rms, cross_max = window_stats(trace, cross, 30.0, end_s)
    figures: dict[str, float] = {
        "c_worn_settle_1pct_s": settle_time_s(t, worn, 0.01),
        "c_worn_err_60s": abs(value_at(t, worn, 60.0)),
        # The curvature error dead reckoning inherits (docs/calibration.md, "What sets the floor").
        "c_diff_err_60s": abs(value_at(t, err_r, 60.0) - value_at(t, err_l, 60.0)),
        "c_r_err_end": abs(err_r[-1]),
        "c_l_err_end": abs(err_l[-1]),
        "l_a_err_end": abs(err_a[-1]),
        "cross_rms_m": cross_rms,
        "cross_max_m": cross_max,
        # The split of cross_rms_m (docs/calibration.md, "What sets the floor"): truth - estimate,
        # and the controller's pose - reference; cross_rms_m^2 is about the sum of their squares.
        "cross_rms_estimate_m": window_stats(trace, estimate_cross_error_m(trace, s.line), 30.0, end_s)[0],
        "cross_rms_controller_m": window_stats(trace, controller_cross_track_m(trace, s.line), 30.0, end_s)[0],
    }
    if s.trajectory.get("kind") == "figure8":
        figures["l_a_err_one_loop"] = abs(value_at(t, err_a, FIGURE8_LOOP_S))
    prior_sigma = next((v for v in trace.l_a_sigma_m if math.isfinite(v)), math.nan)
    figures["l_a_move_per_prior_sigma"] = abs(trace.l_a_m[-1] - trace.l_a_m[0]) / prior_sigma
    figures["cross_rms_10s_m"] = window_stats(trace, cross, 10.0, end_s)[0]
    figures["cross_max_all_m"] = window_stats(trace, cross, 0.0, end_s)[1]
    if s.shift_at_s is not None:
        figures.update(shift_figures(trace, s.shift_at_s, float(s.trajectory["speed"])))
    if s.outage_from_s is not None:
        figures["outage_cross_rms_m"], figures["outage_cross_max_m"] = window_stats(
            trace, cross, s.outage_from_s, s.outage_from_s + 80.0)  # 8 m at 0.1 m/s
    final = trace.final
    if final is not None:
        figures["nis_per_dof"] = float(final.nis_per_dof_recent)
        figures["rejected"] = float(final.rejected)
        figures["clamped"] = float(final.clamped)
    return figures


def umbmark_figures(cfg: Config, seed: int) -> dict[str, float]:
    """`calibrate umbmark --from-truth` from the config's (nominal) parameters."""
    from wmr_drive.tools.calibrate.runs import SimRunner, TruthMeasurer, configured_odometry, simulated_truth
    from wmr_drive.tools.calibrate.umbmark import UmbmarkOptions, run_umbmark

    report = run_umbmark(SimRunner(cfg, seed=seed * 1000), TruthMeasurer(), configured_odometry(cfg),
                         UmbmarkOptions())
    assert report.result is not None
    errs = [abs(e) for e in report.result.relative_to(simulated_truth(cfg))]
    return {"umbmark_err_max": max(errs), "c_r_err_end": errs[0], "c_l_err_end": errs[1], "l_a_err_end": errs[2],
            "e_max_before_m": report.e_max_before_m or math.nan, "e_max_after_m": report.e_max_after_m or math.nan,
            "passes": float(len(report.passes))}


def run_scenario(s: Scenario, seeds: Sequence[int], progress: Progress | None = None) -> list[dict[str, float]]:
    out = []
    for seed in seeds:
        t0 = time.perf_counter()
        if s.kind == "umbmark":
            cfg = load(SIM_CONFIG, [*s.overrides, "sim.slip_noise_m=2.5e-5", f"sim.seed={seed}"])
            figures = umbmark_figures(cfg, seed)
        else:
            cfg = scenario_config(s, seed)
            figures = run_figures(s, cfg, record_run(cfg, dict(s.trajectory)))
        figures["wall_s"] = time.perf_counter() - t0
        out.append(figures)
        if progress is not None:
            progress(f"{s.name} seed {seed}: {figures['wall_s']:.1f} s")
    return out


def aggregate(values: Sequence[float], how: str) -> float:
    if how == "max":
        return max(values) if values else math.nan
    if how == "rms":
        return rms(values)
    if how == "median":
        return statistics.median(values)
    raise ValueError(f"aggregate: {how!r}")


def summarise(results: dict[str, list[dict[str, float]]]) -> dict[str, Any]:
    """Per scenario: each figure's median/p90/max over seeds, and the checks with their verdicts."""
    out: dict[str, Any] = {}
    for s in SCENARIOS:
        runs = results.get(s.name)
        if not runs:
            continue
        keys = sorted({k for r in runs for k in r})
        stats = {k: {"median": percentile([r[k] for r in runs if k in r], 0.5),
                     "p90": percentile([r[k] for r in runs if k in r], 0.9),
                     "max": percentile([r[k] for r in runs if k in r], 1.0),
                     "rms": rms([r[k] for r in runs if k in r])} for k in keys}
        checks = []
        for c in s.checks:
            value = aggregate([r[c.metric] for r in runs], c.aggregate)
            if c.relative_to is not None:
                ref_runs = results.get(c.relative_to)
                ref = aggregate([r[c.metric] for r in ref_runs], c.aggregate) if ref_runs else math.nan
                value = value / ref if ref > 0 else math.inf
            checks.append({"text": c.text, "metric": c.metric, "aggregate": c.aggregate, "value": value,
                           "limit": c.limit, "relative_to": c.relative_to, "passed": bool(value <= c.limit)})
        out[s.name] = {"text": s.text, "seeds": len(runs), "stats": stats, "checks": checks}
    return out


def cost_figures(repeats: int = 300) -> dict[str, Any]:
    """The estimator's cost on this machine (wmr_drive.tools.bench.estimator_cost) and its budget checks."""
    from wmr_drive.tools.bench.estimator_cost import estimator_cost

    cost = estimator_cost(repeats=repeats)
    figures = {"predict_us": cost["predict_us_median"], "predict_us_p99": cost["predict_us_p99"],
               "fix_200ms_us": 1000.0 * cost["fix_ms_median"], "fix_200ms_us_p99": 1000.0 * cost["fix_ms_p99"]}
    stats = {k: {"median": v, "p90": v, "max": v, "rms": v} for k, v in figures.items()}
    checks = [{"text": "predict <= 50 µs per cycle (median)", "metric": "predict_us", "aggregate": "median",
               "value": figures["predict_us"], "limit": 50.0, "relative_to": None,
               "passed": figures["predict_us"] <= 50.0},
              {"text": "a 200 ms-old fix <= 1 ms (median)", "metric": "fix_200ms_us", "aggregate": "median",
               "value": figures["fix_200ms_us"], "limit": 1000.0, "relative_to": None,
               "passed": figures["fix_200ms_us"] <= 1000.0}]
    return {"text": "the estimator alone, timed on this machine (tools/bench/estimator_cost.py)", "seeds": 1,
            "stats": stats, "checks": checks}


def run_benchmark(seeds: Sequence[int], names: Sequence[str] | None = None,
                  progress: Progress | None = None, *, cost: bool = True) -> dict[str, Any]:
    """Every scenario (or those named) over `seeds`, then the estimator's cost; the summary and raw runs."""
    known = {s.name for s in SCENARIOS} | {"cost"}
    unknown = sorted(set(names or ()) - known)
    if unknown:
        raise KeyError(f"unknown scenario {', '.join(unknown)}; expected some of {', '.join(sorted(known))}")
    chosen = [s for s in SCENARIOS if names is None or s.name in names]
    # A relative check needs its reference scenario: run it too.
    needed = {c.relative_to for s in chosen for c in s.checks if c.relative_to}
    chosen = [s for s in SCENARIOS if s in chosen or s.name in needed]
    results = {s.name: run_scenario(s, seeds, progress) for s in chosen}
    summary = summarise(results)
    if cost and (names is None or "cost" in names):
        if progress is not None:
            progress("cost: the estimator alone")
        summary["cost"] = cost_figures()
    return {"seeds": list(seeds), "scenarios": summary, "runs": results}
