"""One external pose fix, as the control thread receives it. Pure value.

A fix is the measured pose of a point M on the robot (marker, tag, antenna) in the world frame
of the fix source (which becomes the frame the controller tracks in). Its lever arm and yaw
offset relative to the axle centre are configured (`localization.lever_arm_m`,
`localization.yaw_offset_rad`), not carried by the fix.

`t_capture_s` is the instant the measurement describes, on the control loop's clock (monotonic
seconds in `run`, simulated seconds in `simulate`): whoever builds a PoseFix maps the source's
stamp to that clock first (the Zenoh ingestion does it for `<prefix>/fix`; a simulated source
in lock-step stamps it directly). Except for a source whose clock is not synchronised with the
robot's (`localization.source_clock: unsynchronised`): then t_capture_s is the source's stamp as
it is (in `run` moved by this host's wall-clock-to-loop-clock offset only), `t_arrival_s` the
instant the fix reached this host on the loop clock, and the localizer re-stamps the fix from the
two (clock.ClockOffset) before the estimator sees it. t_arrival_s is None for every other fix.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["PoseFix", "axle_from_fix", "is_finite", "usable_heading"]


@dataclass(frozen=True, slots=True)
class PoseFix:
    """A pose fix: position [m], optional heading [rad], capture time [s, loop clock], 1-sigma noise.

    theta_rad / std_theta_rad: None for a position-only source (GNSS, UWB); the heading is used
    only when both are given. source: a free label for logs (e.g. "mocap", "sim").
    """

    x_m: float
    y_m: float
    theta_rad: float | None
    t_capture_s: float  # on the control loop's clock
    std_xy_m: float
    std_theta_rad: float | None
    source: str = ""
    t_arrival_s: float | None = None  # loop clock; set only for an unsynchronised source's own stamp


def axle_from_fix(x_m: float, y_m: float, theta_rad: float, lever_arm_m: tuple[float, float]) -> tuple[float, float]:
    """The axle centre whose fix point (lever arm in the robot frame) is at (x_m, y_m)."""
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    dx, dy = lever_arm_m
    return (x_m - dx * c + dy * s, y_m - dx * s - dy * c)


def usable_heading(fix: PoseFix) -> float | None:
    """The fix's heading [rad] if it is usable (given with its sigma), else None."""
    return fix.theta_rad if fix.theta_rad is not None and fix.std_theta_rad is not None else None


def is_finite(fix: PoseFix) -> bool:
    values = [fix.x_m, fix.y_m, fix.t_capture_s, fix.std_xy_m]
    if fix.theta_rad is not None:
        values.append(fix.theta_rad)
    if fix.std_theta_rad is not None:
        values.append(fix.std_theta_rad)
        if not fix.std_theta_rad > 0.0:
            return False
    return all(math.isfinite(v) for v in values) and fix.std_xy_m > 0.0
