"""Dynamics, both modes: speed steps per wheel at two amplitudes, fitted (I/O through a procedure.Robot).

Each configured drive in turn (the other at zero) is stepped up, to zero, down, to zero at a low
and a high amplitude within the limits (steps.step_plan); the command the daemon actually sent
(after its limiter) and the drive's measured speed of those cycles are fitted by identify's
`fit_wheel_dynamics` (dead time beyond the loop's own latency, first-order time constant, gain).
On the floor the moves are guarded by the box (floor_run); the steps cancel, so the robot ends
about where it started.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from wmr_drive.tools.commission.findings import Finding, Wheel
from wmr_drive.tools.commission.procedure import Robot, SessionResult, motion_watch, speed_limits, wheel_speeds
from wmr_drive.tools.commission.robot import Recorded, Watch
from wmr_drive.tools.commission.steps import dynamics_amplitudes, step_plan
from wmr_drive.tools.identify.fit import WheelDynamicsFit, fit_wheel_dynamics, loop_latency_s, select_windows

__all__ = ["STEP_HOLD_S", "record_arrays", "run_dynamics"]

Say = Callable[[str], None]
STEP_HOLD_S = 0.8  # each level of a step is held this long [s] (the lags settle within it)
DEADBAND_GAIN_RATIO = 0.9  # the low amplitude's gain below this share of the high's: a deadband


def record_arrays(records: list[Recorded], drive: Wheel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t [s], command [rad/s], measured [rad/s]) of one drive over the records."""
    t = np.array([r.sample.t_s for r in records], dtype=np.float64)
    if drive == "right":
        u = np.array([r.sample.right_cmd_rad_s for r in records], dtype=np.float64)
        y = np.array([r.sample.right_rad_s for r in records], dtype=np.float64)
    else:
        u = np.array([r.sample.left_cmd_rad_s for r in records], dtype=np.float64)
        y = np.array([r.sample.left_rad_s for r in records], dtype=np.float64)
    return t, u, y


def _fit(robot: Robot, drive: Wheel, start: int, end: int, low_rad_s: float,
         drive_type: str | None) -> WheelDynamicsFit:
    t, u, y = record_arrays(robot.records[start:end], drive)
    windows = select_windows(t, u, min_step_rad_s=0.5 * low_rad_s)
    return fit_wheel_dynamics(t, u, y, period_s=robot.period_s,
                              loop_latency_s=loop_latency_s(drive_type, robot.period_s), windows=windows or None)


def _steps(robot: Robot, drive: Wheel, plan: list[tuple[float, float]], guard: Watch | None,
           result: SessionResult) -> bool:
    lim = speed_limits(robot.core)
    for speed_rad_s, hold_s in plan:
        right, left = wheel_speeds(drive, speed_rad_s, lim)
        found: list[Finding] = []
        watch = motion_watch(robot, drive, found, also=guard) if speed_rad_s else guard
        reason = robot.drive_wheels(right, left, hold_s, label=f"{drive} steps", watch=watch, settle_s=0.0)
        if reason is not None:
            result.add(*(found or [Finding("wrong_way", drive, f"{drive} steps: {reason}; stopped", stop=True)]))
            return False
    return True


def run_dynamics(robot: Robot, result: SessionResult, drive_types: dict[str, str], say: Say,
                 guard: Callable[[], Watch | None] = lambda: None) -> None:
    """Steps and a fit per drive; result.dynamics keyed by the physical wheel when the mapping is known."""
    lim = speed_limits(robot.core)
    wheel_of: dict[str, str] = {r.drive: r.wheel for r in result.roles} if result.roles else {}
    for drive in ("right", "left"):
        radius_m = lim.right_radius_m if drive == "right" else lim.left_radius_m
        low, high = dynamics_amplitudes(radius_m, lim)
        say(f"dynamics: the {drive} drive, steps of ±{low:.2f} and ±{high:.2f} rad/s")
        robot.hold(0.3, f"{drive} steps")
        start = len(robot.records)
        if not _steps(robot, drive, step_plan(low, high, STEP_HOLD_S), guard(), result):
            return
        robot.hold(0.3, f"{drive} steps")
        end = len(robot.records)
        wheel = wheel_of.get(drive, drive)
        try:
            fit = _fit(robot, drive, start, end, low, drive_types.get(drive))
        except ValueError as exc:
            result.add(Finding("dynamics_failed", drive, f"the {drive} drive's steps could not be fitted: {exc}"))
            continue
        result.dynamics[wheel] = fit
        result.windows[wheel] = (start, end)
        _deadband(robot, drive, start, end, low, high, result)


def _deadband(robot: Robot, drive: Wheel, start: int, end: int, low: float, high: float,
              result: SessionResult) -> None:
    """The steady-state gain of each amplitude alone: a much lower gain at the low one is a deadband."""
    _, u, y = record_arrays(robot.records[start:end], drive)
    settle = round(0.4 * STEP_HOLD_S / robot.period_s)  # the level held at least this long: settled
    gains = []
    for amplitude in (low, high):
        held = np.isclose(np.abs(u), amplitude, rtol=1e-3)
        settled = held.copy()
        for lag in range(1, settle + 1):
            settled[lag:] &= held[:-lag]
        settled[:settle] = False
        if settled.sum() < 5:
            return
        gains.append(float(np.mean(y[settled] / u[settled])))
    if gains[0] < DEADBAND_GAIN_RATIO * gains[1]:
        result.add(Finding("deadband", drive, f"the {drive} drive reaches {100 * gains[0]:.0f} % of a {low:.2f} rad/s "
                           f"command but {100 * gains[1]:.0f} % of {high:.2f} rad/s: static friction or a deadband"))
