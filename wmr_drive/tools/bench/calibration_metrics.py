"""What one calibration benchmark run records every cycle, and the figures computed from it.

Everything is judged on ground truth (docs/calibration.md §4.4, trap 3): the cross-track error
is the *true* position against the reference (a line: the perpendicular distance to it; any
other path: the distance to the reference point of the same instant), never the fused pose.
Parameter errors are the estimate against the simulated truth, as fractions. With the fixes'
frame shifted during the run (sim.pose_fixes.frame_shift) the truth is taken in the frame the
fixes report from then on: the frame the robot is told its path is in.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

Line = tuple[tuple[float, float], tuple[float, float]]


@dataclass
class Trace:
    """Per-cycle columns of one run (lists of floats, simulated time t_s [s])."""

    t_s: list[float] = field(default_factory=list)
    true_x_m: list[float] = field(default_factory=list)
    true_y_m: list[float] = field(default_factory=list)
    ref_x_m: list[float] = field(default_factory=list)
    ref_y_m: list[float] = field(default_factory=list)
    ref_theta_rad: list[float] = field(default_factory=list)
    cmd_v_m_s: list[float] = field(default_factory=list)  # the commanded body speed (applied geometry)
    ref_v_m_s: list[float] = field(default_factory=list)  # the reference's speed
    est_x_m: list[float] = field(default_factory=list)  # the pose the controller tracks (fused once fixes come)
    est_y_m: list[float] = field(default_factory=list)
    c_r: list[float] = field(default_factory=list)  # estimates (the configured value until the filter starts)
    c_l: list[float] = field(default_factory=list)
    l_a_m: list[float] = field(default_factory=list)
    l_a_sigma_m: list[float] = field(default_factory=list)
    moving: list[bool] = field(default_factory=list)  # a trajectory is being followed (not yet ended)
    final: Any = None  # the last cycle's localization status (NIS, counts)


def settle_time_s(t_s: Sequence[float], errors: Sequence[float], tolerance: float) -> float:
    """The first time after which |error| stays below tolerance [s]; inf if it ends above."""
    last_bad = -1
    for i, e in enumerate(errors):
        if not abs(e) < tolerance:
            last_bad = i
    if last_bad == len(errors) - 1:
        return math.inf
    return t_s[last_bad + 1]


def value_at(t_s: Sequence[float], values: Sequence[float], at_s: float) -> float:
    """values at the first sample with t >= at_s (the last one if the run is shorter)."""
    for t, v in zip(t_s, values, strict=True):
        if t >= at_s - 1e-9:
            return v
    return values[-1]


def cross_track_m(trace: Trace, line: Line | None) -> list[float]:
    """True cross-track per cycle [m]: to the line, or to the reference point of the same instant."""
    return _to_reference(trace, line, trace.true_x_m, trace.true_y_m)


def controller_cross_track_m(trace: Trace, line: Line | None) -> list[float]:
    """The controller's own view of it [m]: the pose it tracks against the same reference."""
    return _to_reference(trace, line, trace.est_x_m, trace.est_y_m)


def estimate_cross_error_m(trace: Trace, line: Line | None) -> list[float]:
    """Truth minus the controller's pose [m]: across the line (a line), or the distance (any path).

    With the two above this splits the true cross-track into what the estimate got wrong and what
    the controller left: a controller that tracked its pose perfectly would leave exactly this.
    """
    if line is None:
        return [math.hypot(x - ex, y - ey) for x, y, ex, ey in
                zip(trace.true_x_m, trace.true_y_m, trace.est_x_m, trace.est_y_m, strict=True)]
    ux, uy = _direction(line)
    return [abs(-uy * (x - ex) + ux * (y - ey)) for x, y, ex, ey in
            zip(trace.true_x_m, trace.true_y_m, trace.est_x_m, trace.est_y_m, strict=True)]


def _direction(line: Line) -> tuple[float, float]:
    (x0, y0), (x1, y1) = line
    length = math.hypot(x1 - x0, y1 - y0)
    return (x1 - x0) / length, (y1 - y0) / length


def _to_reference(trace: Trace, line: Line | None, xs: Sequence[float], ys: Sequence[float]) -> list[float]:
    if line is None:
        return [math.hypot(x - rx, y - ry) for x, y, rx, ry in zip(xs, ys, trace.ref_x_m, trace.ref_y_m, strict=True)]
    (x0, y0), _ = line
    ux, uy = _direction(line)
    return [abs(-uy * (x - x0) + ux * (y - y0)) for x, y in zip(xs, ys, strict=True)]


def window_stats(trace: Trace, errors: Sequence[float], from_s: float, to_s: float) -> tuple[float, float]:
    """(RMS, max) of errors over from_s <= t <= to_s while the trajectory runs (nan if none)."""
    sel = [e for t, e, moving in zip(trace.t_s, errors, trace.moving, strict=True)
           if from_s - 1e-9 <= t <= to_s + 1e-9 and moving]
    if not sel:
        return (math.nan, math.nan)
    return (math.sqrt(sum(e * e for e in sel) / len(sel)), max(abs(e) for e in sel))


def relative_errors(values: Sequence[float], truth: float) -> list[float]:
    return [v / truth - 1.0 for v in values]


def percentile(values: Sequence[float], q: float) -> float:
    """The q-quantile (0..1) by linear interpolation; nan for no values; inf values sort last."""
    xs = sorted(values)
    if not xs:
        return math.nan
    pos = q * (len(xs) - 1)
    lo = math.floor(pos)
    hi = min(lo + 1, len(xs) - 1)
    if xs[hi] == math.inf:
        return math.inf if pos > lo or xs[lo] == math.inf else xs[lo]
    return xs[lo] + (pos - lo) * (xs[hi] - xs[lo])


def rms(values: Sequence[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    if len(finite) < len(values) or not finite:
        return math.inf if values else math.nan
    return math.sqrt(sum(v * v for v in finite) / len(finite))


def along_track_m(trace: Trace) -> list[float]:
    """True along-track error per cycle [m]: the truth ahead (+) or behind the reference along its heading."""
    return [math.cos(th) * (x - rx) + math.sin(th) * (y - ry) for x, y, rx, ry, th in
            zip(trace.true_x_m, trace.true_y_m, trace.ref_x_m, trace.ref_y_m, trace.ref_theta_rad, strict=True)]


def shift_figures(trace: Trace, from_s: float, path_speed_m_s: float, within_m: float = 0.02) -> dict[str, float]:
    """From from_s on, while the trajectory runs: the commanded body speed's excess over the path
    speed and how far it went backwards [m/s], up to the reference's final deceleration (at the
    path's end the controller settles its last millimetres, backwards too, as in every run); the
    along-track error's largest size after it first came within within_m of zero [m] (inf if it
    never did), and when that was [s after from_s]."""
    sel = [i for i, (t, moving) in enumerate(zip(trace.t_s, trace.moving, strict=True)) if t >= from_s and moving]
    if not sel:
        return {}
    cruise_end = max((i for i in sel if trace.ref_v_m_s[i] >= 0.99 * path_speed_m_s), default=sel[-1])
    speeds = [trace.cmd_v_m_s[i] for i in sel if i <= cruise_end]
    along = along_track_m(trace)
    first = next((i for i in sel if abs(along[i]) < within_m), None)
    return {
        "shift_v_over_path_m_s": max(speeds) - path_speed_m_s,
        "shift_backward_m_s": max(0.0, -min(speeds)),
        "shift_along_after_m": math.inf if first is None else max(abs(along[i]) for i in sel if i >= first),
        "shift_within_after_s": math.inf if first is None else trace.t_s[first] - from_s,
    }
