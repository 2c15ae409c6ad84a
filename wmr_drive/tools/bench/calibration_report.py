"""The calibration benchmark's Markdown report: figures per scenario over the seeds, and the verdicts."""

from __future__ import annotations

import math
from typing import Any

# (figure, label, scale, format): fractions shown in %, metres in mm.
FIGURES: tuple[tuple[str, str, float, str], ...] = (
    ("c_worn_settle_1pct_s", "worn wheel's C within 1 % [s]", 1.0, "{:.1f}"),
    ("c_worn_err_60s", "worn wheel's C error at 60 s [%]", 100.0, "{:.3f}"),
    ("c_diff_err_60s", "|C_r error - C_l error| at 60 s [%]", 100.0, "{:.3f}"),
    ("c_r_err_end", "C_r error at the end [%]", 100.0, "{:.3f}"),
    ("c_l_err_end", "C_l error at the end [%]", 100.0, "{:.3f}"),
    ("l_a_err_end", "l_a error at the end [%]", 100.0, "{:.3f}"),
    ("l_a_err_one_loop", "l_a error after one figure-8 [%]", 100.0, "{:.3f}"),
    ("l_a_move_per_prior_sigma", "l_a moved / its prior sigma", 1.0, "{:.2f}"),
    ("cross_rms_m", "true cross-track RMS, t >= 30 s [mm]", 1000.0, "{:.1f}"),
    ("cross_max_m", "true cross-track max, t >= 30 s [mm]", 1000.0, "{:.1f}"),
    ("cross_rms_estimate_m", "of it: truth - estimate across the path, RMS [mm]", 1000.0, "{:.1f}"),
    ("cross_rms_controller_m", "of it: estimate - reference, RMS [mm]", 1000.0, "{:.1f}"),
    ("cross_rms_10s_m", "true cross-track RMS, t >= 10 s [mm]", 1000.0, "{:.2f}"),
    ("cross_max_all_m", "true cross-track max, the whole run [mm]", 1000.0, "{:.1f}"),
    ("shift_v_over_path_m_s", "after the shift: commanded speed - path speed, max [mm/s]", 1000.0, "{:.1f}"),
    ("shift_backward_m_s", "after the shift: commanded speed backwards, max [mm/s]", 1000.0, "{:.1f}"),
    ("shift_within_after_s", "after the shift: along-track first within 2 cm [s]", 1.0, "{:.1f}"),
    ("shift_along_after_m", "after the shift: along-track error since then, max [mm]", 1000.0, "{:.1f}"),
    ("outage_cross_rms_m", "true cross-track RMS, 8 m without fixes [mm]", 1000.0, "{:.0f}"),
    ("outage_cross_max_m", "true cross-track max, 8 m without fixes [mm]", 1000.0, "{:.0f}"),
    ("umbmark_err_max", "largest parameter error [%]", 100.0, "{:.3f}"),
    ("e_max_before_m", "E_max before [m]", 1.0, "{:.3f}"),
    ("e_max_after_m", "E_max after (the last pass's parameters, no `--verify`) [m]", 1.0, "{:.3f}"),
    ("passes", "passes", 1.0, "{:.0f}"),
    ("nis_per_dof", "NIS per dof (recent mean)", 1.0, "{:.2f}"),
    ("rejected", "fixes rejected", 1.0, "{:.0f}"),
    ("clamped", "parameter clamps", 1.0, "{:.0f}"),
    ("predict_us", "predict per cycle [µs]", 1.0, "{:.1f}"),
    ("fix_200ms_us", "a 200 ms-old fix [µs]", 1.0, "{:.0f}"),
    ("wall_s", "wall time per run [s]", 1.0, "{:.1f}"),
)


def _fmt(value: float, scale: float, fmt: str) -> str:
    if not math.isfinite(value):
        return "never" if value == math.inf else "-"
    return fmt.format(value * scale)


def _check_value(check: dict[str, Any]) -> str:
    if check["relative_to"]:
        return f"{check['value']:.2f}x (limit {check['limit']:g}x)"
    scale = next((s for key, _, s, _ in FIGURES if key == check["metric"]), 1.0)
    fmt = next((f for key, _, _, f in FIGURES if key == check["metric"]), "{:.3g}")
    return f"{_fmt(check['value'], scale, fmt)} (limit {_fmt(check['limit'], scale, fmt)})"


def render(result: dict[str, Any]) -> str:
    """Markdown: one table per scenario (median / p90 / max over the seeds), then the checks."""
    seeds = result["seeds"]
    lines = [f"Calibration benchmark: {len(seeds)} seeds per scenario ({seeds[0]}..{seeds[-1]})", ""]
    verdicts = []
    for name, sc in result["scenarios"].items():
        lines.append(f"### {name}: {sc['text']}")
        lines.append("")
        lines.append("| figure | median | p90 | max |")
        lines.append("|---|---|---|---|")
        for key, label, scale, fmt in FIGURES:
            st = sc["stats"].get(key)
            if st is None:
                continue
            lines.append(f"| {label} | {_fmt(st['median'], scale, fmt)} | {_fmt(st['p90'], scale, fmt)} | "
                         f"{_fmt(st['max'], scale, fmt)} |")
        lines.append("")
        for check in sc["checks"]:
            mark = "PASS" if check["passed"] else "FAIL"
            agg = {"max": "worst seed", "rms": "RMS over seeds", "median": "median"}[check["aggregate"]]
            line = f"- {mark}: {check['text']}: {agg} {_check_value(check)}"
            lines.append(line)
            verdicts.append((name, check["passed"]))
        lines.append("")
    failed = [n for n, ok in verdicts if not ok]
    lines.append(f"{len(verdicts) - len(failed)} of {len(verdicts)} checks passed"
                 + (f"; failed in: {', '.join(sorted(set(failed)))}" if failed else ""))
    return "\n".join(lines)


def render_checks(result: dict[str, Any]) -> str:
    """Markdown: one row per acceptance check (scenario, check, the seeds' figure, verdict)."""
    lines = ["| scenario | check | measured | met? |", "| --- | --- | --- | --- |"]
    for name, sc in result["scenarios"].items():
        for check in sc["checks"]:
            agg = {"max": "worst seed", "rms": "RMS over seeds", "median": "median"}[check["aggregate"]]
            lines.append(f"| {name} | {check['text']} | {agg} {_check_value(check)} | "
                         f"{'yes' if check['passed'] else 'no'} |")
    return "\n".join(lines)
