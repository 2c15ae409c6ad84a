"""What the daemon hands to the outside (telemetry, notify, CLI) every cycle and on request. Pure values.

The control thread fills a `CycleSample` every cycle and replaces the shared reference to it
(an atomic pointer swap, no lock, no copy on the hot path); publishers read the latest one at
their own rate. `StatusSnapshot` is built on request, off the control thread.

Units are in the field names. `wall_time_s` is UNIX time (so other processes on the same host
can measure latency); `t_s` is the control loop's own clock (monotonic, or simulated time).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from wmr_drive.core.localization.localizer import LocalizationStatus

__all__ = ["CycleSample", "StatusSnapshot"]


@dataclass(init=False, slots=True)
class CycleSample:
    """One control cycle's outcome."""

    seq: int = 0
    t_s: float = 0.0
    wall_time_s: float = 0.0
    # Dead-reckoned pose and body velocity.
    x_m: float = 0.0
    y_m: float = 0.0
    theta_rad: float = 0.0
    v_m_s: float = 0.0
    omega_rad_s: float = 0.0
    # Reference at this instant (equal to the pose when nothing is tracked).
    x_ref_m: float = 0.0
    y_ref_m: float = 0.0
    theta_ref_rad: float = 0.0
    v_ref_m_s: float = 0.0  # reference velocity (0 when nothing is tracked)
    omega_ref_rad_s: float = 0.0
    # Tracking errors (docs/controllers.md §5).
    along_track_m: float = 0.0
    cross_track_m: float = 0.0
    distance_m: float = 0.0
    heading_rad: float = 0.0
    # Wheels: command sent this cycle, measured speed, measured angle.
    right_cmd_rad_s: float = 0.0
    right_rad_s: float = 0.0
    right_angle_rad: float = 0.0
    left_cmd_rad_s: float = 0.0
    left_rad_s: float = 0.0
    left_angle_rad: float = 0.0
    state: str = "STARTING"
    # Localization (set only when it is on): x_m, y_m, theta_rad above are then the pose the
    # controller uses (pose_source "fused" or "odometry"), odom_* the raw dead reckoning.
    pose_source: str | None = None
    odom_x_m: float = 0.0
    odom_y_m: float = 0.0
    odom_theta_rad: float = 0.0
    localization: LocalizationStatus | None = None

    def __init__(self, seq: int = 0, t_s: float = 0.0, wall_time_s: float = 0.0, x_m: float = 0.0,
                 y_m: float = 0.0, theta_rad: float = 0.0, v_m_s: float = 0.0, omega_rad_s: float = 0.0,
                 x_ref_m: float = 0.0, y_ref_m: float = 0.0, theta_ref_rad: float = 0.0,
                 v_ref_m_s: float = 0.0, omega_ref_rad_s: float = 0.0, along_track_m: float = 0.0,
                 cross_track_m: float = 0.0, distance_m: float = 0.0, heading_rad: float = 0.0,
                 right_cmd_rad_s: float = 0.0, right_rad_s: float = 0.0, right_angle_rad: float = 0.0,
                 left_cmd_rad_s: float = 0.0, left_rad_s: float = 0.0, left_angle_rad: float = 0.0,
                 state: str = "STARTING", pose_source: str | None = None, odom_x_m: float = 0.0,
                 odom_y_m: float = 0.0, odom_theta_rad: float = 0.0,
                 localization: LocalizationStatus | None = None) -> None:
        # Spelt out: mypyc (`make fast`) leaves a dataclass-made __init__ interpreted, at 5-40x.
        self.seq = seq
        self.t_s = t_s
        self.wall_time_s = wall_time_s
        self.x_m = x_m
        self.y_m = y_m
        self.theta_rad = theta_rad
        self.v_m_s = v_m_s
        self.omega_rad_s = omega_rad_s
        self.x_ref_m = x_ref_m
        self.y_ref_m = y_ref_m
        self.theta_ref_rad = theta_ref_rad
        self.v_ref_m_s = v_ref_m_s
        self.omega_ref_rad_s = omega_ref_rad_s
        self.along_track_m = along_track_m
        self.cross_track_m = cross_track_m
        self.distance_m = distance_m
        self.heading_rad = heading_rad
        self.right_cmd_rad_s = right_cmd_rad_s
        self.right_rad_s = right_rad_s
        self.right_angle_rad = right_angle_rad
        self.left_cmd_rad_s = left_cmd_rad_s
        self.left_rad_s = left_rad_s
        self.left_angle_rad = left_angle_rad
        self.state = state
        self.pose_source = pose_source
        self.odom_x_m = odom_x_m
        self.odom_y_m = odom_y_m
        self.odom_theta_rad = odom_theta_rad
        self.localization = localization


@dataclass(slots=True)
class StatusSnapshot:
    """The daemon's state, for `<prefix>/status` and sd_notify STATUS=."""

    state: str
    fault: str | None
    controller: str
    trajectory: dict[str, Any] | None  # {"kind": "line", "progress": 0.42} or None
    loop: dict[str, float]  # rate_hz, lateness_p99_us, cycle_p99_us, overruns
    drives: dict[str, dict[str, Any]]  # {"right": {"state": "CLOSED_LOOP_CONTROL", "error": 0, ...}}
    counters: dict[str, int] = field(default_factory=dict)  # bad_frames, ... (telemetry adds its own)
    localization: dict[str, Any] | None = None  # mode, configured and estimated geometry, fix counts (when on)
    link: str = "connected"  # the worst link state: "connected", "reconnecting" or "lost"
    # Each link: {"name": "CAN ...", "state": "lost", "error": "send of 0x02D: BrokenPipeError: ...",
    # "losses": 1, "reconnects": 0, "bus_offs": 0}
    links: list[dict[str, Any]] = field(default_factory=list)
