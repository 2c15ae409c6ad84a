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

from dataclasses import dataclass

__all__ = ["PoseFix"]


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
