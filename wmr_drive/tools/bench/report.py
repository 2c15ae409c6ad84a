"""The machine header, the targets, medians over repeats and the text table of `wmr-drive bench`."""

from __future__ import annotations

import datetime as dt
import math
import os
import platform
import statistics
from collections.abc import Sequence
from typing import Any

SECTIONS = ("loop", "cpu", "telemetry", "simulate", "startup")

# (section, key, comparison, target, label): issue 19's acceptance on this 2-core machine, and the
# earlier targets still in force (pose latency, start-up).
TARGETS: tuple[tuple[str, str, str, float, str], ...] = (
    ("cpu", "daemon_minus_baseline_pp", "<=", 1.5,
     "daemon CPU minus the bare loop's, live subscriber [points of a core]"),
    ("loop", "cycle_p50_us", "<=", 150.0, "cycle compute time p50 [µs]"),
    ("loop", "lateness_p99_minus_baseline_us", "<=", 200.0, "loop lateness p99 minus the bare baseline's [µs]"),
    ("telemetry", "pose_age_p50_us", "<=", 1000.0, "pose latency p50, publish -> other process [µs]"),
    ("simulate", "process_real_time_factor", ">=", 250.0, "simulate, 1000 s of the diagonal, whole process [x]"),
    ("startup", "start_to_ready_s", "<=", 1.5, "process start -> READY [s]"),
)

# Row labels of the table: (section, key, label, format).
ROWS: tuple[tuple[str, str, str, str], ...] = (
    ("loop", "period_p50_ms", "period p50 [ms]", "{:.3f}"),
    ("loop", "lateness_p50_us", "lateness p50 [µs]", "{:.0f}"),
    ("loop", "lateness_p99_us", "lateness p99 [µs]", "{:.0f}"),
    ("loop", "lateness_max_us", "lateness max [µs]", "{:.0f}"),
    ("loop", "overruns", "overruns", "{:.0f}"),
    ("loop", "cycle_p50_us", "cycle compute p50 [µs]", "{:.0f}"),
    ("loop", "cycle_p99_us", "cycle compute p99 [µs]", "{:.0f}"),
    ("loop", "telemetry_on_loop_p50_us", "telemetry puts on the control thread, p50 per publish [µs]", "{:.0f}"),
    ("loop", "telemetry_on_loop_p99_us", "telemetry puts on the control thread, p99 per publish [µs]", "{:.0f}"),
    ("loop", "baseline_lateness_p50_us", "baseline lateness p50 [µs]", "{:.0f}"),
    ("loop", "baseline_lateness_p99_us", "baseline lateness p99 [µs]", "{:.0f}"),
    ("loop", "baseline_lateness_max_us", "baseline lateness max [µs]", "{:.0f}"),
    ("loop", "lateness_p99_minus_baseline_us", "lateness p99 - baseline [µs]", "{:+.0f}"),
    ("loop", "lateness_p99_ratio_to_baseline", "lateness p99 / baseline", "{:.2f}"),
    ("loop", "phases_run_cycle_p50_us", "cycle compute p50, no subscriber, split [µs]", "{:.0f}"),
    ("loop", "read_p50_us", "cycle p50: read (poll, feedback, commands) [µs]", "{:.0f}"),
    ("loop", "update_p50_us", "cycle p50: update (state machine step) [µs]", "{:.0f}"),
    ("loop", "write_p50_us", "cycle p50: write (drive calls, end_cycle) [µs]", "{:.0f}"),
    ("loop", "publish_p50_us", "cycle p50: publish (sample hand-over) [µs]", "{:.0f}"),
    ("loop", "python_can_p50_us", "cycle p50: inside python-can [µs]", "{:.0f}"),
    ("loop", "python_can_recv_p50_us", "  of which recv (select, read, parse) [µs]", "{:.0f}"),
    ("loop", "python_can_send_p50_us", "  of which send (format, one sendall per frame) [µs]", "{:.0f}"),
    ("loop", "python_can_share_pct", "python-can's share of a cycle, p50 [%]", "{:.0f}"),
    ("loop", "without_python_can_p50_us", "cycle compute p50 without python-can [µs]", "{:.0f}"),
    ("cpu", "daemon_pct_of_one_core", "daemon CPU, live subscriber [% of a core]", "{:.1f}"),
    ("cpu", "daemon_system_pct_of_one_core", "  of which in the kernel [% of a core]", "{:.1f}"),
    ("cpu", "daemon_no_subscriber_pct_of_one_core", "daemon CPU, no subscriber [% of a core]", "{:.1f}"),
    ("cpu", "baseline_loop_pct_of_one_core", "bare 100 Hz sleep loop [% of a core]", "{:.1f}"),
    ("cpu", "daemon_minus_baseline_pp", "daemon - bare loop, live subscriber [points]", "{:+.1f}"),
    ("cpu", "daemon_no_subscriber_minus_baseline_pp", "daemon - bare loop, no subscriber [points]", "{:+.1f}"),
    ("cpu", "daemon_to_baseline_ratio", "daemon / bare loop, live subscriber", "{:.1f}"),
    ("cpu", "sim_pct_of_one_core", "wmr-drive sim CPU [% of a core]", "{:.1f}"),
    ("cpu", "machine_busy_pct_of_all_cores", "whole machine busy [% of all cores]", "{:.0f}"),
    ("telemetry", "pose_age_p50_us", "pose age on arrival p50 [µs]", "{:.0f}"),
    ("telemetry", "pose_age_p99_us", "pose age on arrival p99 [µs]", "{:.0f}"),
    ("telemetry", "transport_age_p50_us", "bare Zenoh put -> subscriber p50 [µs]", "{:.0f}"),
    ("telemetry", "transport_age_p99_us", "bare Zenoh put -> subscriber p99 [µs]", "{:.0f}"),
    ("telemetry", "lateness_p99_no_subscriber_us", "lateness p99, no subscriber [µs]", "{:.0f}"),
    ("telemetry", "lateness_p99_frozen_subscriber_us", "lateness p99, frozen subscriber [µs]", "{:.0f}"),
    ("telemetry", "telemetry_on_loop_max_frozen_subscriber_us", "longest publish on the control thread, frozen [µs]",
     "{:.0f}"),
    ("telemetry", "frozen_minus_none_lateness_p99_us", "frozen - none, lateness p99 [µs]", "{:+.0f}"),
    ("telemetry", "frozen_telemetry_dropped", "samples dropped for the frozen one", "{:.0f}"),
    ("simulate", "process_real_time_factor", "simulate 1000 s, whole process [x real time]", "{:.0f}"),
    ("simulate", "real_time_factor", "simulate 1000 s, loop alone [x real time]", "{:.0f}"),
    ("simulate", "process_wall_time_s", "simulate 1000 s, process wall time [s]", "{:.2f}"),
    ("simulate", "wall_time_s", "simulate 1000 s, loop wall time [s]", "{:.2f}"),
    ("simulate", "pure_process_real_time_factor", "simulate, pure sources, same run [x] (--compiled)", "{:.0f}"),
    ("simulate", "speed_up_over_pure", "compiled / pure speed, whole process [x] (--compiled)", "{:.2f}"),
    ("startup", "start_to_ready_s", "start -> READY, median [s]", "{:.2f}"),
    ("startup", "start_to_ready_max_s", "start -> READY, max [s]", "{:.2f}"),
)


def machine_info() -> dict[str, Any]:
    """CPU model, cores, Python, kernel, date and the 1-minute load average at the start."""
    model = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        load_1m = os.getloadavg()[0]
    except OSError:
        load_1m = math.nan
    return {
        "cpu_model": model,
        "cores": os.cpu_count() or 0,
        "python": platform.python_version(),
        "implementation": platform.python_implementation(),
        "kernel": platform.release(),
        "date": dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "load_avg_1m_at_start": load_1m,
    }


def evaluate_targets(results: dict[str, Any]) -> list[dict[str, Any]]:
    """Each target with the measured value and whether it is met."""
    out = []
    for section, key, op, target, label in TARGETS:
        value = float(results.get(section, {}).get(key, math.nan))
        met = math.isfinite(value) and (value <= target if op == "<=" else value >= target)
        out.append({"section": section, "key": key, "label": label, "target": f"{op} {target:g}",
                    "measured": value, "met": met})
    return out


def median_results(repeats: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Per-number medians of the sections over repeated benches; targets re-evaluated on them."""
    first = repeats[0]
    merged: dict[str, Any] = {"machine": first["machine"], "seconds": first["seconds"], "repeats": len(repeats),
                              "build": first.get("build", "pure")}
    for section in SECTIONS:
        merged[section] = {}
        for key, value in first[section].items():
            if isinstance(value, int | float):
                merged[section][key] = statistics.median(float(r[section][key]) for r in repeats)
        merged[section]["per_repeat"] = {
            key: [r[section][key] for r in repeats] for key, value in first[section].items()
            if isinstance(value, int | float)
        }
    merged["targets"] = evaluate_targets(merged)
    merged["each"] = list(repeats)
    return merged


def _fmt(fmt: str, value: Any) -> str:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return "n/a"
    return fmt.format(number) if math.isfinite(number) else "n/a"


def render_table(results: dict[str, Any]) -> str:
    """The text report: machine header, one row per measurement, then the targets."""
    m = results["machine"]
    repeats = results.get("repeats", 1)
    lines = [
        f"wmr-drive bench — {m['date']}",
        f"machine: {m['cpu_model']}, {m['cores']} cores, {m['implementation']} {m['python']}, "
        f"Linux {m['kernel']}, load avg {m['load_avg_1m_at_start']:.2f} at start",
        f"build: {results.get('build', 'pure')} sources; phase {results['seconds']:g} s per real-time run"
        + (f", medians of {repeats} repeats" if repeats > 1 else ""),
        "",
    ]
    width = max(len(label) for _, _, label, _ in ROWS)
    current = ""
    for section, key, label, fmt in ROWS:
        if section != current:
            current = section
            lines.append(f"[{section}]")
        lines.append(f"  {label:<{width}}  {_fmt(fmt, results[section].get(key))}")
    threads = results["cpu"].get("daemon_threads_pct")
    if isinstance(threads, dict) and threads:
        top = ", ".join(f"{name} {pct:.1f}" for name, pct in list(threads.items())[:6])
        lines.append(f"  daemon threads [% of a core]: {top}")
    lines.append("")
    lines.append("[targets]")
    twidth = max(len(t["label"]) for t in results["targets"])
    for t in results["targets"]:
        verdict = "met" if t["met"] else "NOT MET"
        lines.append(f"  {t['label']:<{twidth}}  {t['target']:>8}  {_fmt('{:.4g}', t['measured']):>8}  {verdict}")
    return "\n".join(lines)
