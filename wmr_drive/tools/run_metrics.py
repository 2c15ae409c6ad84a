"""Metrics over one run log (a `simulate` or `record` CSV): the numbers of the paper's tables.

Pure functions over numpy arrays, plus a CSV loader. Units: m, rad, s, m/s, rad/s.
Definitions used by the report (docs/controllers.md defines no convergence time):

- trajectory start: the first row whose state is TRACKING (t = 0 of every metric);
- motion window: from the trajectory start to the row where the reference position stops
  changing (the line's end), or the end of the log if it never stops;
- steady value: the mean over the last 20 % of the motion window (docs/controllers.md §8);
- settling time of an error: the time from the trajectory start after which the error stays
  within a tolerance of its steady value until the end of the motion window;
- convergence time (below a threshold): the time after which |error| stays below the threshold
  until the end of the motion window. None means "never" (still outside at the end);
- x and y errors (the paper's "x axis" / "y axis", Tables II and Fig. 8): x_ref - x, y_ref - y
  in the world frame; their convergence uses the same 1 cm threshold as e_c.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from wmr_drive.core.kinematics import DiffDriveGeometry

__all__ = [
    "CONVERGENCE_DISTANCE_M",
    "FLOAT_COLUMNS",
    "REFERENCE_VELOCITY_COLUMNS",
    "SETTLE_DISTANCE_M",
    "SETTLE_HEADING_RAD",
    "STEADY_FRACTION",
    "TRUTH_COLUMNS",
    "RunLog",
    "RunMetrics",
    "average_wheel_speeds",
    "body_velocity",
    "convergence_time_s",
    "ground_truth_errors",
    "limits",
    "load_run_csv",
    "motion_window",
    "run_metrics",
    "settling_time_s",
    "steady_value",
    "tracking_errors",
    "trajectory_start_index",
]

Array = npt.NDArray[np.float64]

STEADY_FRACTION = 0.2  # docs/controllers.md §8: steady values over the last 20 % of a run
SETTLE_DISTANCE_M = 1e-3  # e_c settled: within 1 mm of its steady value
SETTLE_HEADING_RAD = 1e-3  # e_theta settled: within 1 mrad of its steady value
CONVERGENCE_DISTANCE_M = 0.01  # e_c converged: below 1 cm

FLOAT_COLUMNS = (
    "t_s", "x_m", "y_m", "theta_rad", "x_ref_m", "y_ref_m", "theta_ref_rad",
    "along_track_m", "cross_track_m", "distance_m", "heading_err_rad",
    "right_cmd_rad_s", "left_cmd_rad_s", "right_rad_s", "left_rad_s",
)
TRUTH_COLUMNS = ("true_x_m", "true_y_m", "true_theta_rad")
REFERENCE_VELOCITY_COLUMNS = ("v_ref_m_s", "omega_ref_rad_s")  # simulate logs since issue 16; optional


@dataclass(frozen=True)
class RunLog:
    """One run, column by column (one entry per control cycle or telemetry sample)."""

    columns: Mapping[str, Array]  # every FLOAT_COLUMNS entry, plus TRUTH_COLUMNS etc. when present
    state: tuple[str, ...]

    def __getitem__(self, name: str) -> Array:
        return self.columns[name]

    def __len__(self) -> int:
        return len(self.state)

    @property
    def has_truth(self) -> bool:
        """True when the simulator's ground-truth pose is in the log (simulate, not record)."""
        return all(c in self.columns and np.isfinite(self.columns[c]).any() for c in TRUTH_COLUMNS)


def _as_float(text: str) -> float:
    try:
        return float(text)
    except ValueError:  # record CSVs leave a cell empty when a part of a cycle was lost
        return math.nan


def load_run_csv(path: str | Path) -> RunLog:
    """Read a `simulate` or `record` CSV; missing cells become NaN; truth columns are optional."""
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader, [])
        missing = [c for c in FLOAT_COLUMNS if c not in header]
        if missing:
            raise ValueError(f"{path}: not a run log: missing column(s) {', '.join(missing)}")
        rows = [row for row in reader if row]
    names = [c for c in (*FLOAT_COLUMNS, *TRUTH_COLUMNS, *REFERENCE_VELOCITY_COLUMNS) if c in header]
    where = [header.index(c) for c in names]
    try:  # fast path (simulate logs): every cell a number, parsed in C
        table = np.loadtxt(path, delimiter=",", skiprows=1, usecols=where, ndmin=2, dtype=np.float64, encoding="utf-8")
    except ValueError:  # record logs leave a cell empty when a part of a cycle was lost
        table = np.array([[_as_float(row[i]) if i < len(row) else math.nan for i in where] for row in rows],
                         dtype=np.float64).reshape(len(rows), len(where))
    if table.shape[0] != len(rows):
        raise ValueError(f"{path}: rows of unequal length")
    state_at = header.index("state") if "state" in header else None
    states = tuple(row[state_at] if state_at is not None and state_at < len(row) else "" for row in rows)
    return RunLog({c: table[:, k].copy() for k, c in enumerate(names)}, states)


# ---------------------------------------------------------------------------- windows
def trajectory_start_index(state: Sequence[str]) -> int:
    """Index of the first TRACKING row (the trajectory's t = 0); 0 when there is none."""
    for i, s in enumerate(state):
        if s == "TRACKING":
            return i
    return 0


def motion_window(x_ref_m: Array, y_ref_m: Array, start_index: int = 0) -> tuple[int, int]:
    """(first, end) row indices, end exclusive, of the part where the reference moves.

    The end is one past the last row whose reference position differs from the row before;
    a reference that never moves (hold) or never stops gives the rest of the log.
    """
    n = len(x_ref_m)
    moved = np.flatnonzero((np.diff(x_ref_m[start_index:]) != 0.0) | (np.diff(y_ref_m[start_index:]) != 0.0))
    if len(moved) == 0:
        return start_index, n
    return start_index, min(n, start_index + int(moved[-1]) + 2)


def steady_value(values: Array, fraction: float = STEADY_FRACTION) -> float:
    """Mean of the last `fraction` of `values`, NaNs ignored (NaN if there is nothing)."""
    if len(values) == 0:
        return math.nan
    tail = values[len(values) - max(1, round(len(values) * fraction)) :]
    finite = tail[np.isfinite(tail)]
    return float(np.mean(finite)) if len(finite) else math.nan


# ---------------------------------------------------------------------------- convergence
def convergence_time_s(t_s: Array, error: Array, threshold: float) -> float | None:
    """Time from t_s[0] after which |error| stays <= threshold to the last sample [s].

    0.0 when it never leaves the band, None when the last sample is outside it.
    NaN samples (lost telemetry) neither break nor make convergence: they are skipped.
    """
    keep = np.isfinite(error)
    t, e = t_s[keep], np.abs(error[keep])
    if len(e) == 0 or e[-1] > threshold:
        return None
    outside = np.flatnonzero(e > threshold)
    if len(outside) == 0:
        return 0.0
    # Converged at the first sample back inside the band after the last excursion.
    return float(t[outside[-1] + 1] - t_s[0])


def settling_time_s(t_s: Array, error: Array, tolerance: float, fraction: float = STEADY_FRACTION) -> float | None:
    """Time after which `error` stays within `tolerance` of its steady value [s]; None: never."""
    steady = steady_value(error, fraction)
    if not math.isfinite(steady):
        return None
    return convergence_time_s(t_s, error - steady, tolerance)


# ---------------------------------------------------------------------------- kinematics
def body_velocity(right_rad_s: Array, left_rad_s: Array, geometry: DiffDriveGeometry) -> tuple[Array, Array]:
    """(v [m/s], omega [rad/s]) from wheel speeds by the forward kinematics (docs/controllers.md §2, eq. 7)."""
    rim_right = geometry.right_radius_m * right_rad_s
    rim_left = geometry.left_radius_m * left_rad_s
    return 0.5 * (rim_right + rim_left), (rim_right - rim_left) / (2.0 * geometry.track_half_width_m)


def tracking_errors(
    x_m: Array, y_m: Array, theta_rad: Array, x_ref_m: Array, y_ref_m: Array, theta_ref_rad: Array,
) -> tuple[Array, Array, Array, Array]:
    """(along, cross, distance [m], heading [rad]) of a pose against a reference (docs/controllers.md §5)."""
    dx, dy = x_ref_m - x_m, y_ref_m - y_m
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    heading = np.angle(np.exp(1j * (theta_ref_rad - theta_rad)))  # wrap to (-pi, pi]
    return c * dx + s * dy, -s * dx + c * dy, np.hypot(dx, dy), heading


def limits(values: Array) -> tuple[float, float]:
    """(min, max) over the finite values; (nan, nan) if there are none."""
    finite = values[np.isfinite(values)]
    if len(finite) == 0:
        return math.nan, math.nan
    return float(np.min(finite)), float(np.max(finite))


def average_wheel_speeds(right_rad_s: Array, left_rad_s: Array) -> tuple[float, float]:
    """Mean measured (right, left) wheel speeds [rad/s], NaNs ignored."""
    return float(np.nanmean(right_rad_s)), float(np.nanmean(left_rad_s))


def ground_truth_errors(log: RunLog) -> dict[str, float]:
    """Odometry against the simulator's truth and truth against the reference [m].

    odom_vs_truth_end_m / _max_m: |p_odometry - p_true| at the last row / its maximum;
    truth_vs_ref_end_m: |p_ref - p_true| at the last row; truth_cross_track_end_m: the truth's
    cross-track error there. Empty when the log has no truth columns.
    """
    if not log.has_truth:
        return {}
    tx, ty, tth = log["true_x_m"], log["true_y_m"], log["true_theta_rad"]
    odom_truth = np.hypot(log["x_m"] - tx, log["y_m"] - ty)
    _, cross, dist, _ = tracking_errors(tx, ty, tth, log["x_ref_m"], log["y_ref_m"], log["theta_ref_rad"])
    return {
        "odom_vs_truth_end_m": float(odom_truth[-1]),
        "odom_vs_truth_max_m": float(np.nanmax(odom_truth)),
        "truth_vs_ref_end_m": float(dist[-1]),
        "truth_cross_track_end_m": float(cross[-1]),
    }


# ---------------------------------------------------------------------------- one run's table values
@dataclass(frozen=True)
class RunMetrics:
    """The table values of one run (times relative to the trajectory start) [s, m, rad, m/s, rad/s]."""

    start_t_s: float
    motion_end_t_s: float
    settle_distance_s: float | None  # e_c within SETTLE_DISTANCE_M of its steady value
    settle_heading_s: float | None  # e_theta within SETTLE_HEADING_RAD of its steady value
    converge_distance_s: float | None  # e_c below CONVERGENCE_DISTANCE_M
    converge_x_s: float | None  # |x_ref - x| below CONVERGENCE_DISTANCE_M
    converge_y_s: float | None  # |y_ref - y| below CONVERGENCE_DISTANCE_M
    x_err_peak_m: float  # largest |x_ref - x| and |y_ref - y| over the motion window
    y_err_peak_m: float
    y_err_peak_t_s: float  # when |y_ref - y| peaks (since the trajectory start)
    steady_x_err_m: float
    steady_y_err_m: float
    steady_omega_rms_rad_s: float  # RMS body yaw rate over the steady window: "vibration" if large
    theta_min_rad: float
    theta_max_rad: float
    heading_err_min_rad: float
    heading_err_max_rad: float
    v_min_m_s: float
    v_max_m_s: float
    omega_min_rad_s: float
    omega_max_rad_s: float
    right_avg_rad_s: float
    left_avg_rad_s: float
    steady_along_m: float
    steady_cross_m: float
    steady_distance_m: float
    steady_heading_rad: float
    truth: Mapping[str, float]


def run_metrics(log: RunLog, geometry: DiffDriveGeometry) -> RunMetrics:
    """Every table value of one run over its motion window (see the module docstring)."""
    i0 = trajectory_start_index(log.state)
    a, b = motion_window(log["x_ref_m"], log["y_ref_m"], i0)
    w = slice(a, b)
    t = log["t_s"][w]
    dist, head = log["distance_m"][w], log["heading_err_rad"][w]
    v, omega = body_velocity(log["right_rad_s"][w], log["left_rad_s"][w], geometry)
    th_lo, th_hi = limits(log["theta_rad"][w])
    he_lo, he_hi = limits(head)
    v_lo, v_hi = limits(v)
    om_lo, om_hi = limits(omega)
    right_avg, left_avg = average_wheel_speeds(log["right_rad_s"][w], log["left_rad_s"][w])
    ex, ey = log["x_ref_m"][w] - log["x_m"][w], log["y_ref_m"][w] - log["y_m"][w]
    y_peak = int(np.nanargmax(np.abs(ey))) if len(ey) else 0
    tail = omega[len(omega) - max(1, round(len(omega) * STEADY_FRACTION)):]
    return RunMetrics(
        start_t_s=float(log["t_s"][a]),
        motion_end_t_s=float(log["t_s"][b - 1]),
        settle_distance_s=settling_time_s(t, dist, SETTLE_DISTANCE_M),
        settle_heading_s=settling_time_s(t, head, SETTLE_HEADING_RAD),
        converge_distance_s=convergence_time_s(t, dist, CONVERGENCE_DISTANCE_M),
        converge_x_s=convergence_time_s(t, ex, CONVERGENCE_DISTANCE_M),
        converge_y_s=convergence_time_s(t, ey, CONVERGENCE_DISTANCE_M),
        x_err_peak_m=float(np.nanmax(np.abs(ex))), y_err_peak_m=float(np.abs(ey[y_peak])),
        y_err_peak_t_s=float(t[y_peak] - t[0]),
        steady_x_err_m=steady_value(ex), steady_y_err_m=steady_value(ey),
        steady_omega_rms_rad_s=float(np.sqrt(np.nanmean(tail * tail))),
        theta_min_rad=th_lo, theta_max_rad=th_hi,
        heading_err_min_rad=he_lo, heading_err_max_rad=he_hi,
        v_min_m_s=v_lo, v_max_m_s=v_hi, omega_min_rad_s=om_lo, omega_max_rad_s=om_hi,
        right_avg_rad_s=right_avg, left_avg_rad_s=left_avg,
        steady_along_m=steady_value(log["along_track_m"][w]),
        steady_cross_m=steady_value(log["cross_track_m"][w]),
        steady_distance_m=steady_value(dist),
        steady_heading_rad=steady_value(head),
        truth=ground_truth_errors(log),
    )
