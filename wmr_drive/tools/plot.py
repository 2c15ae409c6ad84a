"""`wmr-drive plot RUN.csv`: one or more run logs in the layout of the paper's Fig. 8 (a)-(m).

Panels (our assignment; the paper's exact panel order is not available here):
(a) trajectory y(x) over the reference, (b) x(t), (c) x error, (d) y(t), (e) y error,
(f) theta(t), (g) heading error, (h) along-track error, (i) cross-track error,
(j) right wheel speed, (k) left wheel speed, (l) body v, (m) body omega, and, when the log has
the simulator's truth, (n) |odometry - truth|. Time is since the trajectory start [s], on a
linear axis (`--log-time`: linear to 1 s and logarithmic after, the paper's layout). Simulate
logs also carry the reference velocity, drawn dotted in (l) and (m).

matplotlib is an optional extra (`pip install wmr-drive[plot]`); it is imported lazily and
always with the non-interactive Agg backend.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.tools.run_metrics import (
    Array,
    RunLog,
    body_velocity,
    load_run_csv,
    tracking_errors,
    trajectory_start_index,
)

__all__ = ["Series", "add_arguments", "layout_figure", "pyplot", "run", "trajectory_figure"]

PoseSource = Literal["odometry", "truth"]
PAPER_GEOMETRY = DiffDriveGeometry(wheel_radius_m=0.11, track_half_width_m=0.32)  # Table I
FULL_RESOLUTION_S = 5.0  # keep every row of the first seconds (the transients); thin the rest
MAX_POINTS = 4000  # per series and panel after the first seconds: keeps figures fast and small
# Row indices into a log's columns: numpy's stubs accept only integer (or bool) arrays as indices.
RowIndex = npt.NDArray[np.int64]


@dataclass(frozen=True)
class Series:
    """One run to draw: its log, the geometry for body velocities, and its line style."""

    label: str
    log: RunLog
    geometry: DiffDriveGeometry = PAPER_GEOMETRY
    color: str | None = None
    linestyle: str = "-"


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend (imported here: matplotlib is optional)."""
    try:
        import matplotlib
    except ImportError:
        raise RuntimeError("plotting needs matplotlib: pip install 'wmr-drive[plot]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _rows(log: RunLog) -> RowIndex:
    """Row indices to draw: from the trajectory start, all of the first seconds, then thinned."""
    i0 = trajectory_start_index(log.state)
    t = log["t_s"][i0:] - log["t_s"][i0]
    idx = np.arange(i0, len(log), dtype=np.int64)
    early = t <= FULL_RESOLUTION_S
    late = idx[~early]
    step = max(1, int(np.ceil(len(late) / MAX_POINTS)))
    late_kept = late[::step]
    if len(late) and late_kept[-1] != late[-1]:
        late_kept = np.append(late_kept, late[-1])  # keep the final sample
    return np.concatenate([idx[early], late_kept])


@dataclass(frozen=True)
class _Curves:
    t_s: Array
    x_m: Array
    y_m: Array
    theta_rad: Array
    x_ref_m: Array
    y_ref_m: Array
    theta_ref_rad: Array
    along_m: Array
    cross_m: Array
    heading_rad: Array
    right_rad_s: Array
    left_rad_s: Array
    v_m_s: Array
    omega_rad_s: Array
    odom_truth_m: Array | None
    v_ref_m_s: Array | None  # the reference velocity, when the log has it (simulate logs)
    omega_ref_rad_s: Array | None


def _curves(s: Series, pose: PoseSource) -> _Curves:
    log, rows = s.log, _rows(s.log)
    t0 = log["t_s"][trajectory_start_index(log.state)]
    ref = (log["x_ref_m"][rows], log["y_ref_m"][rows], log["theta_ref_rad"][rows])
    if pose == "truth" and log.has_truth:
        x, y, th = log["true_x_m"][rows], log["true_y_m"][rows], log["true_theta_rad"][rows]
        along, cross, _, heading = tracking_errors(x, y, th, *ref)
    else:
        x, y, th = log["x_m"][rows], log["y_m"][rows], log["theta_rad"][rows]
        along, cross, heading = log["along_track_m"][rows], log["cross_track_m"][rows], log["heading_err_rad"][rows]
    right, left = log["right_rad_s"][rows], log["left_rad_s"][rows]
    v, omega = body_velocity(right, left, s.geometry)
    odom_truth = None
    if log.has_truth:
        odom_truth = np.hypot(log["x_m"][rows] - log["true_x_m"][rows], log["y_m"][rows] - log["true_y_m"][rows])
    v_ref = log.columns.get("v_ref_m_s")
    omega_ref = log.columns.get("omega_ref_rad_s")
    return _Curves(log["t_s"][rows] - t0, x, y, th, *ref, along, cross, heading, right, left, v, omega, odom_truth,
                   None if v_ref is None else v_ref[rows], None if omega_ref is None else omega_ref[rows])


def _style(s: Series, index: int) -> dict[str, Any]:
    return {"color": s.color or f"C{index % 10}", "linestyle": s.linestyle, "linewidth": 1.2}


def _reference_of(series: Sequence[Series]) -> tuple[Array, Array]:
    """The reference path to draw: the first series' (all runs share one trajectory)."""
    log = series[0].log
    i0 = trajectory_start_index(log.state)
    return log["x_ref_m"][i0:], log["y_ref_m"][i0:]


# (title, y label, y scale, whether it depends on the pose source), in axes order (b)..(n).
_PANELS = [
    ("(b) x position", "x [m]", "linear", True),
    ("(c) x error x_ref − x", "error [m] (symlog)", "err", True),
    ("(d) y position", "y [m]", "linear", True),
    ("(e) y error y_ref − y", "error [m] (symlog)", "err", True),
    ("(f) orientation θ", "θ [rad]", "linear", True),
    ("(g) orientation error θ_ref − θ", "error [rad] (symlog)", "err", True),
    ("(h) along-track error e_t", "e_t [m] (symlog)", "err", True),
    ("(i) cross-track error e_n", "e_n [m] (symlog)", "err", True),
    ("(j) right wheel speed ω₁", "ω₁ [rad/s] (symlog)", "wheel", False),
    ("(k) left wheel speed ω₂", "ω₂ [rad/s] (symlog)", "wheel", False),
    ("(l) body velocity v", "v [m/s]", "linear", False),
    ("(m) body yaw rate ω", "ω [rad/s] (symlog)", "yaw", False),
    ("(n) |odometry − truth|", "distance [m] (symlog)", "dist", False),
]
_SYMLOG = {"err": 1e-3, "wheel": 1.0, "yaw": 0.1, "dist": 1e-4}  # linear thresholds of the y axes


def _draw_series(ax_traj: Any, axes: Sequence[Any], series: Sequence[Series], curves: Sequence[_Curves]) -> None:
    """Every run's curves, and the reference (dotted black) from the first one."""
    x_ref, y_ref = _reference_of(series)
    ax_traj.plot(x_ref, y_ref, color="black", linestyle=":", linewidth=2.0, label="reference")
    for k, (s, c) in enumerate(zip(series, curves, strict=True)):
        st = _style(s, k)
        ax_traj.plot(c.x_m, c.y_m, label=s.label, **st)
        ys: list[Array | None] = [
            c.x_m, c.x_ref_m - c.x_m, c.y_m, c.y_ref_m - c.y_m, c.theta_rad, c.heading_rad,
            c.along_m, c.cross_m, c.right_rad_s, c.left_rad_s, c.v_m_s, c.omega_rad_s, c.odom_truth_m,
        ]
        for ax, values in zip(axes, ys, strict=True):
            if values is not None:
                ax.plot(c.t_s, values, **st)
    first = curves[0]
    refs = [(axes[0], first.x_ref_m), (axes[2], first.y_ref_m), (axes[4], first.theta_ref_rad)]
    if first.v_ref_m_s is not None and first.omega_ref_rad_s is not None:
        refs += [(axes[10], first.v_ref_m_s), (axes[11], first.omega_ref_rad_s)]
    for ax, values in refs:
        ax.plot(first.t_s, values, color="black", linestyle=":", linewidth=2.0)


def _style_axes(axes: Sequence[Any], which: str, log_time: bool) -> None:
    for ax, (name, ylabel, scale, by_pose) in zip(axes, _PANELS, strict=True):
        ax.set_title(f"{name} ({which})" if by_pose else name)
        if log_time:  # linear to 1 s, logarithmic after: the first-second transients and a 140 s line both show
            ax.set_xscale("symlog", linthresh=1.0)
            ax.set_xlabel("time since trajectory start [s] (symlog)")
        else:
            ax.set_xlabel("time since trajectory start [s]")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        if scale in _SYMLOG:
            ax.set_yscale("symlog", linthresh=_SYMLOG[scale])
        if scale == "dist":
            ax.set_ylim(bottom=0.0)
    for ax in (axes[0], axes[2]):  # positions grow linearly over the whole run: linear time reads best
        ax.set_xscale("linear")
        ax.set_xlabel("time since trajectory start [s]")


def layout_figure(
    series: Sequence[Series],
    out_path: str | Path,
    *,
    title: str,
    pose: PoseSource = "odometry",
    dpi: int = 80,
    log_time: bool = False,
) -> Path:
    """Write the 13(+1)-panel figure of `series` to a PNG; return its path.

    pose: which pose the position/orientation/error panels show: the odometry (the controller's
    view) or the simulator's ground truth (needs the truth columns; falls back to odometry).
    log_time: time axes linear to 1 s and logarithmic after (the paper's figure layout);
    default: linear time.
    """
    if not series:
        raise ValueError("layout_figure: no series to plot")
    plt = pyplot()
    which = "true" if pose == "truth" else "odometry"
    fig = plt.figure(figsize=(15, 19), dpi=dpi, layout="constrained")
    gs = fig.add_gridspec(5, 3)
    ax_traj = fig.add_subplot(gs[0:2, 0])
    cells = [gs[0, 1], gs[0, 2], gs[1, 1], gs[1, 2]] + [gs[r, c] for r in range(2, 5) for c in range(3)]
    axes = [fig.add_subplot(cell) for cell in cells]
    curves = [_curves(s, pose) for s in series]
    _draw_series(ax_traj, axes, series, curves)
    ax_traj.set_title(f"(a) trajectory ({which} pose) over the reference")
    ax_traj.set_xlabel("x [m]")
    ax_traj.set_ylabel("y [m]")
    ax_traj.set_aspect("equal", adjustable="datalim")
    ax_traj.grid(True, alpha=0.3)
    _style_axes(axes, which, log_time)
    if not any(c.odom_truth_m is not None for c in curves):
        axes[-1].set_axis_off()
        axes[-1].text(0.5, 0.5, "(n) no ground truth in this log", ha="center", va="center",
                      transform=axes[-1].transAxes)
    fig.suptitle(title, fontsize=14)
    handles, labels = ax_traj.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=min(4, len(labels)), fontsize=10)
    out = Path(out_path)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


def trajectory_figure(
    series: Sequence[Series],
    out_path: str | Path,
    *,
    title: str,
    zoom_m: float = 1.0,
    pose: PoseSource = "odometry",
    dpi: int = 80,
) -> Path:
    """A small two-panel PNG: whole trajectories over the reference and the first `zoom_m` m."""
    if not series:
        raise ValueError("trajectory_figure: no series to plot")
    plt = pyplot()
    fig, (ax_all, ax_zoom) = plt.subplots(1, 2, figsize=(10, 4.6), dpi=dpi, layout="constrained")
    x_ref, y_ref = _reference_of(series)
    curves = [_curves(s, pose) for s in series]
    for ax in (ax_all, ax_zoom):
        ax.plot(x_ref, y_ref, color="black", linestyle=":", linewidth=2.0, label="reference")
        for k, (s, c) in enumerate(zip(series, curves, strict=True)):
            ax.plot(c.x_m, c.y_m, label=s.label, **_style(s, k))
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.grid(True, alpha=0.3)
    ax_all.set_aspect("equal", adjustable="datalim")
    ax_all.set_title("whole run")
    ax_zoom.set_xlim(-0.1 * zoom_m, zoom_m)
    ax_zoom.set_ylim(-0.1 * zoom_m, zoom_m)
    ax_zoom.set_aspect("equal")
    ax_zoom.set_title(f"first {zoom_m:g} m")
    ax_zoom.legend(fontsize=8, loc="upper left")
    fig.suptitle(title, fontsize=11)
    out = Path(out_path)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


# ---------------------------------------------------------------------------- CLI
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("csv", nargs="+",
                        help="run log(s) (CSV or .mcap) from `wmr-drive simulate --log` or `wmr-drive record`")
    parser.add_argument("--out", help="PNG file (default: the first CSV with .png)")
    parser.add_argument("--title", help="figure title (default: the CSV names)")
    parser.add_argument("--log-time", action="store_true",
                        help="time axes linear to 1 s, logarithmic after (the paper's figure layout); default linear")
    parser.add_argument("--truth", action="store_true",
                        help="show the simulator's ground-truth pose instead of the odometry (simulate logs)")
    parser.add_argument("--wheel-radius-m", type=float, default=PAPER_GEOMETRY.wheel_radius_m,
                        help="nominal wheel radius R for the body velocities [m] (default: Table I, 0.11)")
    parser.add_argument("--track-half-width-m", type=float, default=PAPER_GEOMETRY.track_half_width_m,
                        help="l_a for the body velocities [m] (default: Table I, 0.32)")
    parser.add_argument("--right-radius-multiplier", type=float, default=1.0, help="C1 (default 1)")
    parser.add_argument("--left-radius-multiplier", type=float, default=1.0, help="C2 (default 1)")


def _load_run(path: str) -> RunLog:
    """A CSV log, or an MCAP one (`.mcap`: tools.mcap_log)."""
    if path.lower().endswith(".mcap"):
        from wmr_drive.tools.mcap_log import load_run_mcap

        return load_run_mcap(path)
    return load_run_csv(path)


def run(args: argparse.Namespace) -> int:
    """Plot the CSV(s); 0 on success, 2 on a bad file or a missing matplotlib."""
    try:
        geometry = DiffDriveGeometry(args.wheel_radius_m, args.track_half_width_m,
                                     args.right_radius_multiplier, args.left_radius_multiplier)
        series = [Series(Path(p).stem, _load_run(p), geometry) for p in args.csv]
        for p, s in zip(args.csv, series, strict=True):
            if len(s.log) == 0:
                raise ValueError(f"{p}: no rows")
        out = Path(args.out) if args.out else Path(args.csv[0]).with_suffix(".png")
        title = args.title or ", ".join(Path(p).name for p in args.csv)
        layout_figure(series, out, title=title, pose="truth" if args.truth else "odometry", log_time=args.log_time)
    except (OSError, ValueError, RuntimeError) as exc:
        print(f"wmr-drive plot: {exc}", file=sys.stderr)
        return 2
    print(out)
    return 0
