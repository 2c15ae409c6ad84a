"""What a session found, for a person and for a program: the summary, the JSON, the report files.

The summary says what was found, what to change and why; `--json` gives
`{"findings": [...], "changes": {...}, "dynamics": {...}}`; `--report DIR` writes the summary,
the JSON and one PNG per wheel (the steps, the measured speed and the fitted model run freely);
`--log FILE` the CSV of `simulate` for every cycle of the session.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from wmr_drive.tools.commission.procedure import SessionResult
from wmr_drive.tools.commission.robot import Recorded

__all__ = ["GEAR_NOTE", "report_json", "result_json", "summary", "write_log", "write_report"]

GEAR_NOTE = ("a wheel's scale cannot tell a gear ratio error from a radius error (both are travel per motor "
             "turn): the gear ratio is corrected; measure the wheel radius with a tape measure")


def dynamics_json(result: SessionResult) -> dict[str, dict[str, float]]:
    """Per wheel: its own dead time, the total with the loop's latency beside it, the lag, the gain, the fit error."""
    return {wheel: {"delay_s": round(fit.delay_s, 4), "total_delay_s": round(fit.total_delay_s, 4),
                    "time_constant_s": round(fit.time_constant_s, 4), "gain": round(fit.gain, 4),
                    "fit_rms_rad_s": round(fit.fit_rms_rad_s, 4)}
            for wheel, fit in result.dynamics.items()}


def result_json(result: SessionResult) -> dict[str, Any]:
    """`--json`: exactly {"findings", "changes", "dynamics"} (a stop is a finding with "stop": true)."""
    return {"findings": [f.to_json() for f in result.findings], "changes": dict(result.changes),
            "dynamics": dynamics_json(result)}


def report_json(result: SessionResult, mode: str) -> dict[str, Any]:
    """The report's commission.json: the --json result with the mode, the geometry and the drives at bring-up."""
    out: dict[str, Any] = {"mode": mode, **result_json(result), "stopped": result.stopped}
    g = result.geometry
    if g is not None:
        out["geometry"] = {"right_scale": round(g.right_scale, 5), "left_scale": round(g.left_scale, 5),
                           "track_half_width_m": round(g.track_half_width_m, 5)}
    if result.drives:
        out["drives"] = result.drives
    return out


def summary(result: SessionResult, mode: str) -> str:
    lines = [f"commission ({mode}):"]
    for name, info in result.drives.items():
        lines.append(f"  {name} drive: state {info.get('state')}, error {info.get('error')}"
                     f"{' (' + str(info.get('error_text')) + ')' if info.get('error_text') else ''}"
                     f"{', ' + str(info.get('bus_voltage')) if info.get('bus_voltage') else ''}"
                     f"{', ' + str(info.get('info')) if info.get('info') else ''}")
    lines.append("found:")
    lines.extend(f"  - {'STOP: ' if f.stop else ''}{f.text}" for f in result.findings)
    g = result.geometry
    if g is not None:
        lines.append(f"  scales (true travel over commanded, per configured drive): right {g.right_scale:.4f}, "
                     f"left {g.left_scale:.4f}; half track {g.track_half_width_m:.4f} m")
        lines.append(f"  note: {GEAR_NOTE}")
    if result.dynamics:
        lines.append("dynamics (commanded to measured wheel speed, per wheel):")
        for wheel, fit in result.dynamics.items():
            lines.append(f"  {wheel}: dead time {1000 * fit.delay_s:.1f} ms (total with the loop's own "
                         f"{1000 * fit.total_delay_s:.1f} ms), time constant {1000 * fit.time_constant_s:.1f} ms, "
                         f"gain {fit.gain:.3f}; fit error {fit.fit_rms_rad_s:.3f} rad/s RMS (free run), "
                         f"{fit.one_step_rms_rad_s:.3f} one step")
    if result.changes:
        lines.append("change (drives.<wheel> is the drive that turns that wheel, forward when told forward):")
        lines.extend(f"  {key}: {json.dumps(value)}" for key, value in result.changes.items())
    elif not result.stopped:
        lines.append("nothing to change")
    else:
        lines.append("nothing changed: fix what stopped the session, then run commission again")
    return "\n".join(lines)


def write_log(path: str, records: list[Recorded], extra: Any = None) -> None:
    """Every cycle of the session as the CSV `simulate --log` writes (the truth NaN on a real robot)."""
    from wmr_drive.cli.csv_log import CsvLog

    with open(path, "w", newline="", encoding="utf-8") as fh:
        log = CsvLog(fh, extra)
        for r in records:
            log.add(r.sample.t_s, r.sample, r.truth)
        log.flush()


def _plot_wheel(path: Path, wheel: str, records: list[Recorded], drive: str, fit: Any, period_s: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from wmr_drive.tools.commission.dynamics_run import record_arrays
    from wmr_drive.tools.identify.fit import model_output

    t, u, y = record_arrays(records, drive)  # type: ignore[arg-type]
    model = model_output(t, u, y, fit, period_s=period_s)
    fig, ax = plt.subplots(figsize=(9, 4))
    t0 = t[0] if len(t) else 0.0
    ax.plot(t - t0, u, label="commanded (after the limiter)", lw=1.0)
    ax.plot(t - t0, y, label="measured", lw=1.0)
    label = f"model: {1000 * fit.total_delay_s:.0f} ms, tau {1000 * fit.time_constant_s:.0f} ms, K {fit.gain:.2f}"
    ax.plot(t - t0, model, "--", label=label, lw=1.0)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("wheel speed [rad/s]")
    ax.set_title(f"{wheel} wheel: steps and the fitted model (fit error {fit.fit_rms_rad_s:.3f} rad/s RMS)")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_report(out_dir: str, result: SessionResult, mode: str, records: list[Recorded],
                 period_s: float) -> list[Path]:
    """DIR/summary.txt, DIR/commission.json and DIR/<wheel>.png per identified wheel; the files written."""
    root = Path(out_dir)
    root.mkdir(parents=True, exist_ok=True)
    written = [root / "summary.txt", root / "commission.json"]
    written[0].write_text(summary(result, mode) + "\n", encoding="utf-8")
    written[1].write_text(json.dumps(report_json(result, mode), indent=2) + "\n", encoding="utf-8")
    drive_of: dict[str, str] = {r.wheel: r.drive for r in result.roles} if result.roles else {}
    for wheel, fit in result.dynamics.items():
        start, end = result.windows[wheel]
        if not math.isfinite(fit.time_constant_s):
            continue
        path = root / f"{wheel}.png"
        _plot_wheel(path, wheel, records[start:end], drive_of.get(wheel, wheel), fit, period_s)
        written.append(path)
    return written
