"""Re-anchoring the reference along its path at the robot's pose (after a re-acquisition). Pure.

After `lost`, the filter re-initialises where the agreeing fixes put the robot (docs/localization.md,
decision 8): in a shifted frame that is tens of centimetres from where the held reference stands.
Handing the jump to the controller, even rate-limited, makes it chase the reference along the
path: faster than the path, then backwards. Instead (state_machine_localization.reanchor) the
trajectory's clock is moved so that the reference stands level with the robot along the path
(the along-track part of the jump becomes a time shift the robot never drives), the reference
resumes from rest with its clock ramped up at the acceleration limit, and the cross-track part
reaches the controller at localization.reanchor_lateral_fraction x the path's speed (a shallow
approach, not a swerve); the heading part at decision 6's rate. docs/localization.md, decision 15.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from wmr_drive.core.trajectories import Trajectory

__all__ = ["MIN_SPEED_M_S", "Resume", "along_track_m", "reanchored_time_s"]

_TOLERANCE_M = 1e-4  # along-track residual at which the search stops
MIN_SPEED_M_S = 0.02  # a reference slower than this (at rest, turning on the spot) is not re-timed
_ITERATIONS = 8


@dataclass(slots=True)
class Resume:
    """A re-anchored trajectory resuming: since [s] (loop clock), its clock's ramp from rest [s]
    (state_machine_localization.ramp_reference)."""

    trajectory: Trajectory
    since_s: float
    ramp_s: float


def along_track_m(trajectory: Trajectory, t_s: float, x_m: float, y_m: float) -> tuple[float, float, float]:
    """(how far (x_m, y_m) is ahead of the reference at t_s along its heading [m], that heading's
    cos, sin)."""
    ref = trajectory.sample(t_s)
    c, s = math.cos(ref.theta_rad), math.sin(ref.theta_rad)
    return c * (x_m - ref.x_m) + s * (y_m - ref.y_m), c, s


def reanchored_time_s(trajectory: Trajectory, t_s: float, x_m: float, y_m: float) -> float:
    """The trajectory time near t_s [s] whose reference is level with (x_m, y_m) along the path.

    Newton steps along the path (along-track residual / reference speed), kept within
    [0, duration); t_s itself where the reference does not move (at rest, on the spot, at the end).
    """
    end_s = trajectory.duration_s
    if not 0.0 <= t_s < end_s:
        return t_s
    t = t_s
    for _ in range(_ITERATIONS):
        ref = trajectory.sample(t)
        if abs(ref.v_m_s) < MIN_SPEED_M_S:
            break
        ahead, _, _ = along_track_m(trajectory, t, x_m, y_m)
        if abs(ahead) < _TOLERANCE_M:
            break
        t_next = min(max(t + ahead / ref.v_m_s, 0.0), math.nextafter(end_s, 0.0))
        if t_next == t:
            break
        t = t_next
    return t
