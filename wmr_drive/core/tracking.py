"""Tracking errors of the robot against the reference (Fig. 1 of the paper).

# spec: docs/controllers.md §5. With Delta = p_d - p expressed in the robot frame:
#   e_t (along-track) = cos th dx + sin th dy    positive: the robot is behind the reference
#   e_n (cross-track) = -sin th dx + cos th dy   positive: the reference is on the robot's left
#   e_c (distance)    = |Delta|,   e_th = wrap(th_d - th) to (-pi, pi]
Units: m, rad. Pure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from wmr_drive.core.angles import wrap_to_pi
from wmr_drive.core.trajectories import Reference

__all__ = ["TrackingErrors", "tracking_errors"]


@dataclass(init=False, slots=True)
class TrackingErrors:
    """Errors of the pose against the reference [m, m, m, rad]."""

    along_track_m: float = 0.0
    cross_track_m: float = 0.0
    distance_m: float = 0.0
    heading_rad: float = 0.0

    def __init__(self, along_track_m: float = 0.0, cross_track_m: float = 0.0, distance_m: float = 0.0,
                 heading_rad: float = 0.0) -> None:
        # Spelt out: mypyc (`make fast`) leaves a dataclass-made __init__ interpreted, at 5-40x.
        self.along_track_m = along_track_m
        self.cross_track_m = cross_track_m
        self.distance_m = distance_m
        self.heading_rad = heading_rad


def tracking_errors(
    x_m: float, y_m: float, theta_rad: float, ref: Reference, out: TrackingErrors | None = None
) -> TrackingErrors:
    """Errors of the pose (x_m, y_m, theta_rad) against `ref`; fills and returns `out` if given."""
    err = out if out is not None else TrackingErrors()
    dx = ref.x_m - x_m
    dy = ref.y_m - y_m
    c = math.cos(theta_rad)
    s = math.sin(theta_rad)
    err.along_track_m = c * dx + s * dy
    err.cross_track_m = -s * dx + c * dy
    err.distance_m = math.hypot(dx, dy)
    err.heading_rad = wrap_to_pi(ref.theta_rad - theta_rad)
    return err
