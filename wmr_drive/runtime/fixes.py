"""Pose fixes from the network: checked and stamped on the control loop's clock, on the caller's thread.

A fix message (`<prefix>/fix`, decoded by the telemetry layer) carries its capture time as UNIX
time, or none: then it is stamped at arrival minus `localization.latency_s`. The capture time is
mapped to the loop's clock through the offset between the wall clock and the loop's clock read
together at arrival (both clocks on this host). With `localization.source_clock: synchronised`
(the default) the source's clock must be synchronised with this host's (chrony, PTP) and a stamp
in the future is rejected. With `unsynchronised` the stamp may be on any clock (ahead, behind, a
source's own uptime): no future check; the fix also carries its arrival time on the loop clock,
read here, and the control thread's localizer re-stamps it from the estimated offset
(core/localization/clock.py). The control thread applies the fix; nothing here touches its state.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from wmr_drive.core.localization import LocalizationParams, PoseFix
from wmr_drive.core.state_machine_types import CommandError

__all__ = ["MAX_FIX_FUTURE_S", "fix_from_message"]

# A capture stamp more than this far in the future of the wall clock is out of range (the
# source's clock is ahead): a fix may not claim to describe a pose the robot has not reached.
MAX_FIX_FUTURE_S = 0.05
_MAX_ABS_M = 1.0e6


def fix_from_message(
    params: LocalizationParams,
    loop_clock: Callable[[], float],
    wall_clock: Callable[[], float],
    *,
    x_m: float,
    y_m: float,
    theta_rad: float | None = None,
    t_capture_unix_s: float | None = None,
    std_xy_m: float | None = None,
    std_theta_rad: float | None = None,
    source: str = "",
) -> PoseFix:
    """The PoseFix for a received message; raises CommandError naming what is wrong.

    Defaults: std_xy_m from `fix_std_xy_m`; a heading without std_theta_rad takes
    `fix_std_theta_rad`, or is dropped when that is not configured (position-only).
    """
    for name, value in (("x_m", x_m), ("y_m", y_m), ("theta_rad", theta_rad), ("std_xy_m", std_xy_m),
                        ("std_theta_rad", std_theta_rad), ("t_capture_s", t_capture_unix_s)):
        if value is not None and not (isinstance(value, int | float) and math.isfinite(value)):
            raise CommandError(f"fix: {name} must be a finite number, got {value!r}")
    if abs(x_m) > _MAX_ABS_M or abs(y_m) > _MAX_ABS_M:
        raise CommandError(f"fix: x_m, y_m must be within ±{_MAX_ABS_M:g} m")
    if std_xy_m is not None and not std_xy_m > 0.0:
        raise CommandError(f"fix: std_xy_m must be > 0, got {std_xy_m!r}")
    if std_theta_rad is not None and not std_theta_rad > 0.0:
        raise CommandError(f"fix: std_theta_rad must be > 0, got {std_theta_rad!r}")
    now_loop_s = loop_clock()
    t_arrival_s: float | None = None
    if t_capture_unix_s is None:
        t_capture_s = now_loop_s - params.latency_s
    else:
        age_s = wall_clock() - t_capture_unix_s
        if params.source_clock == "unsynchronised":
            t_arrival_s = now_loop_s  # the source's clock may be ahead: its offset is estimated, not checked
        elif age_s < -MAX_FIX_FUTURE_S:
            raise CommandError(f"fix: t_capture_s is {-age_s:.3f} s in the future (clocks not synchronised?)")
        t_capture_s = now_loop_s - age_s  # too old for the history: counted as too_old by the filter
    heading_std = std_theta_rad if std_theta_rad is not None else params.default_std_theta_rad
    use_heading = theta_rad is not None and heading_std is not None
    return PoseFix(
        x_m=float(x_m), y_m=float(y_m),
        theta_rad=float(theta_rad) if use_heading and theta_rad is not None else None,
        t_capture_s=t_capture_s,
        std_xy_m=float(std_xy_m) if std_xy_m is not None else params.default_std_xy_m,
        std_theta_rad=float(heading_std) if use_heading and heading_std is not None else None,
        source=source, t_arrival_s=t_arrival_s,
    )
