"""One wheel's velocity loop as a first-order lag with dead time, fitted to commanded and measured speeds.

What is identified is the drive's closed velocity loop as the daemon sees it: the commanded wheel
speed u (what the daemon sent, after its own limiter) to the measured wheel speed y, sampled at
the control period T. The continuous model is a dead time theta, then a first-order lag of time
constant tau and steady-state gain K. With u held over each period, its exact discrete form for
theta = (d + f)·T (d whole periods, 0 <= f < 1) is

    y[k+1] = a·y[k] + b·((1 - g)·u[k-d] + g·u[k-d-1]),   a = exp(-T/tau),  b = K·(1 - a),

with g = (exp(-(1 - f)·T/tau) - a) / (1 - a) the share of the period that still sees the older
command. The fit: for each whole delay d in 0..D, least squares of y[k+1] on (y[k], u[k-d],
u[k-d-1]) over the same rows; the d with the smallest residual wins; g = b2 / (b1 + b2) of that
fit (clipped to [0, 1]) gives the fraction, turned into f by inverting the formula above; then
(a, b) once more with g fixed. Units: s, rad/s. Pure (numpy only, no I/O).

The total dead time counts from the cycle that sends a command to the reading that shows it as
the daemon sees it: (d + f)·T plus one control period, so an ideal drive (y[k+1] = u[k]) has
one period, the least any loop has (a log sampled coarser than the loop, such as a `record` CSV at
the telemetry rate, still counts one control period, not one sample period). What the
daemon's own pipeline adds on the emulated drives (measured with sim.motor_delay_s 0:
`loop_latency_s`) is taken off to give the wheel's own dead time.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = [
    "LOOP_LATENCY_PERIODS",
    "LOOP_LATENCY_S",
    "WheelDynamicsFit",
    "fit_wheel_dynamics",
    "loop_latency_s",
    "model_output",
    "select_windows",
]

Array = npt.NDArray[np.float64]
Window = tuple[int, int]

# The dead time the daemon's own pipeline adds, in control periods, per drive type: measured by this
# fit on the lock-step simulator with sim.motor_delay_s 0 and a 0.08 s lag (docs/commissioning.md,
# "identify"). ODrive and RoboClaw: a command sent in cycle k is in the reading of cycle k + 1 (one
# period); CiA 402: RPDOs act and TPDOs sample at the next SYNC, one period more.
LOOP_LATENCY_PERIODS = {"odrive": 1, "roboclaw": 1, "cia402": 2}
LOOP_LATENCY_S = 0.01  # ODrive and RoboClaw at the default 100 Hz
_GAP_TOLERANCE = 0.25  # a sample spacing off the period by more than this share breaks the regression


def loop_latency_s(drive_type: str | None, period_s: float) -> float:
    """The loop's own latency [s] for a drive type (`drives.<wheel>.type`) at a control period [s];
    an unknown or unnamed type: one period, what any loop has at least."""
    return LOOP_LATENCY_PERIODS.get(drive_type or "", 1) * period_s


@dataclass(frozen=True)
class WheelDynamicsFit:
    """One wheel's identified dynamics [s, rad/s]; `gain` is measured over commanded (1: exact)."""

    delay_s: float  # the wheel's own dead time: total_delay_s minus the loop's latency, >= 0
    total_delay_s: float  # the whole dead time from command to measurement as the daemon sees it
    time_constant_s: float  # first-order lag (0: the wheel settles within one period)
    gain: float  # steady-state measured speed over commanded speed
    fit_rms_rad_s: float  # RMS of the model run freely from each window's start against y
    one_step_rms_rad_s: float  # RMS of the one-step-ahead residual
    samples: int  # regression rows used


def _finite_run(ok: npt.NDArray[np.bool_], k: npt.NDArray[np.int64], lags: int) -> npt.NDArray[np.bool_]:
    """For each index in k: ok[k - lags .. k] all true (k >= lags assumed)."""
    bad = np.concatenate([[0], np.cumsum(~ok)])
    return np.asarray(bad[k + 1] - bad[k - lags] == 0)


def _rows(t_s: Array, u: Array, y: Array, period_s: float, windows: Sequence[Window],
          lags: int) -> npt.NDArray[np.int64]:
    """Regression rows k (target y[k+1]) inside the windows, evenly sampled and finite over all lags."""
    n = len(y)
    in_window = np.zeros(n, dtype=bool)
    for i0, i1 in windows:
        in_window[max(0, i0): max(0, min(n, i1) - 1)] = True  # k + 1 stays inside the window
    k = np.flatnonzero(in_window)
    k = k[(k >= lags) & (k + 1 < n)]
    if len(k) == 0:
        return k.astype(np.int64)
    dt = np.diff(t_s)
    even = np.concatenate([np.abs(dt - period_s) <= _GAP_TOLERANCE * period_s, [False]])
    keep = _finite_run(even, k, lags) & _finite_run(np.isfinite(u), k, lags)
    keep &= np.isfinite(y[k]) & np.isfinite(y[k + 1])
    return np.asarray(k[keep], dtype=np.int64)


def _lstsq(columns: Sequence[Array], target: Array) -> tuple[Array, float]:
    """(coefficients, residual sum of squares) of target on the columns."""
    x = np.column_stack(columns)
    coef = np.linalg.lstsq(x, target, rcond=None)[0]
    resid = target - x @ coef
    return np.asarray(coef, dtype=np.float64), float(resid @ resid)


def _fraction_from_share(g: float, a: float) -> float:
    """The delay's fraction of a period f from the interpolation share g (inverse of the module formula)."""
    if a <= 1e-9 or a >= 1.0:
        return g  # no lag within a period: the share is the fraction
    return 1.0 - math.log(a + g * (1.0 - a)) / math.log(a)


def _share_from_fraction(f: float, a: float) -> float:
    if a <= 1e-9 or a >= 1.0:
        return f
    return (math.exp((1.0 - f) * math.log(a)) - a) / (1.0 - a)


def _delayed(u: Array, k: npt.NDArray[np.int64], d: int, g: float) -> Array:
    return np.asarray((1.0 - g) * u[k - d] + g * u[k - d - 1], dtype=np.float64)


def fit_wheel_dynamics(
    t_s: Array,
    command_rad_s: Array,
    measured_rad_s: Array,
    *,
    period_s: float,
    loop_latency_s: float,
    max_delay_s: float = 0.2,
    windows: Sequence[Window] | None = None,
    control_period_s: float | None = None,
) -> WheelDynamicsFit:
    """Fit dead time, time constant and gain of one wheel (see the module docstring).

    t_s [s], command_rad_s and measured_rad_s [rad/s]: one entry per sample, period_s apart
    (rows next to a gap or a NaN are left out). windows: index ranges [i0, i1) to fit over
    (select_windows); None: the whole record. control_period_s: the daemon's loop period when
    the log is sampled coarser (None: period_s). ValueError when the data cannot give a fit.
    """
    t = np.asarray(t_s, dtype=np.float64)
    u = np.asarray(command_rad_s, dtype=np.float64)
    y = np.asarray(measured_rad_s, dtype=np.float64)
    if not (len(t) == len(u) == len(y)):
        raise ValueError("t_s, command_rad_s and measured_rad_s differ in length")
    if not period_s > 0.0:
        raise ValueError(f"period_s: expected > 0, got {period_s}")
    d_max = max(0, math.floor(max_delay_s / period_s + 1e-9))
    spans = [(0, len(y))] if windows is None else list(windows)
    k = _rows(t, u, y, period_s, spans, d_max + 1)
    if len(k) < 10:
        raise ValueError(f"only {len(k)} usable samples: too few to fit (need 10)")
    target = y[k + 1]
    fits = [_lstsq([y[k], u[k - d], u[k - d - 1]], target) for d in range(d_max + 1)]
    d = int(np.argmin([rss for _, rss in fits]))
    _, b1, b2 = fits[d][0]
    scale = float(np.max(np.abs(u[k]))) if len(k) else 0.0
    if scale == 0.0 or not abs(b1 + b2) > 1e-6:
        raise ValueError("the command does not excite the wheel (no response to it in the data)")
    g = min(1.0, max(0.0, float(b2 / (b1 + b2))))
    (a, b), rss = _lstsq([y[k], _delayed(u, k, d, g)], target)
    if not a < 1.0:
        raise ValueError(f"the fitted response does not settle (pole {a:.4f} >= 1): not a first-order lag")
    a_clipped = max(a, 0.0)
    tau = -period_s / math.log(a_clipped) if a_clipped > 1e-9 else 0.0
    loop_period_s = period_s if control_period_s is None else control_period_s
    total = (d + _fraction_from_share(g, a_clipped)) * period_s + loop_period_s
    gain = float(b / (1.0 - a))
    partial = WheelDynamicsFit(
        delay_s=max(0.0, total - loop_latency_s), total_delay_s=total, time_constant_s=tau, gain=gain,
        fit_rms_rad_s=math.nan, one_step_rms_rad_s=math.sqrt(rss / len(k)), samples=len(k),
    )
    free = model_output(t, u, y, partial, period_s=period_s, windows=spans, control_period_s=loop_period_s)
    err = free - y
    err = err[np.isfinite(err)]
    rms = float(np.sqrt(np.mean(err * err))) if len(err) else math.nan
    return dataclasses.replace(partial, fit_rms_rad_s=rms)


def model_output(
    t_s: Array,
    command_rad_s: Array,
    measured_rad_s: Array,
    fit: WheelDynamicsFit,
    *,
    period_s: float,
    windows: Sequence[Window] | None = None,
    control_period_s: float | None = None,
) -> Array:
    """The fitted model run freely over each window from the measured speed at its start [rad/s].

    NaN outside the windows; where a sample is missing or uneven the model restarts from the
    measurement after it. This is what a simulator twin with these dynamics would show.
    period_s and control_period_s as given to fit_wheel_dynamics.
    """
    t = np.asarray(t_s, dtype=np.float64)
    u = np.asarray(command_rad_s, dtype=np.float64)
    y = np.asarray(measured_rad_s, dtype=np.float64)
    a = math.exp(-period_s / fit.time_constant_s) if fit.time_constant_s > 0.0 else 0.0
    b = fit.gain * (1.0 - a)
    loop_period_s = period_s if control_period_s is None else control_period_s
    steps = max(0.0, (fit.total_delay_s - loop_period_s) / period_s)  # beyond the period every loop has
    d = math.floor(steps + 1e-9)
    g = _share_from_fraction(min(1.0, max(0.0, steps - d)), a)
    out = np.full(len(y), np.nan)
    spans = [(0, len(y))] if windows is None else windows
    for i0, i1 in spans:
        k = _rows(t, u, y, period_s, [(i0, i1)], d + 1)
        valid = set(k.tolist())
        drive = np.full(len(y), np.nan)
        if len(k):
            drive[k] = _delayed(u, k, d, g)
        state = math.nan
        for j in range(max(0, i0), min(len(y), i1) - 1):
            if not math.isfinite(state):
                state = float(y[j])
                if math.isfinite(state):
                    out[j] = state
            if j in valid:
                state = a * state + b * float(drive[j])
                out[j + 1] = state
            else:
                state = math.nan
    return out


def select_windows(
    t_s: Array,
    command_rad_s: Array,
    *,
    min_step_rad_s: float,
    span_s: float = 0.2,
    before_s: float = 0.3,
    after_s: float = 1.0,
) -> list[Window]:
    """Index ranges [i0, i1) around each change of the command by at least min_step_rad_s [rad/s]
    within span_s [s] (a step, or a limiter's ramp), from before_s before it to after_s after it
    (the response settling); overlapping ranges are merged. Empty when the command never changes
    that much: a recorded run at constant speed shows no dynamics.
    """
    t = np.asarray(t_s, dtype=np.float64)
    u = np.asarray(command_rad_s, dtype=np.float64)
    n = len(u)
    if n < 2:
        return []
    dt = np.diff(t)
    dt = dt[np.isfinite(dt) & (dt > 0.0)]
    if len(dt) == 0:
        return []
    period = float(np.median(dt))
    m = max(1, round(span_s / period))
    if n <= m:
        return []
    change = np.abs(u[m:] - u[:-m])
    marked = np.flatnonzero(np.nan_to_num(change, nan=0.0) >= min_step_rad_s) + m  # end of the changing span
    before, after = round(before_s / period), round(after_s / period)
    windows: list[Window] = []
    for end in marked.tolist():
        i0, i1 = max(0, end - m - before), min(n, end + after + 1)
        if windows and i0 <= windows[-1][1]:
            windows[-1] = (windows[-1][0], max(windows[-1][1], i1))
        else:
            windows.append((i0, i1))
    return windows
