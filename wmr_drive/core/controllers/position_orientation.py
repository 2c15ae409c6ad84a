"""B. The position-orientation controller (eqs. 10-13): v = Kp e_t, omega = Ko e_theta.

# spec: docs/controllers.md §6B. p_dot = Kp (p_d - p) (eq. 10) and theta_dot = Ko e_theta (eq. 11),
# rotated into the body with M^-1 (eq. 12); the lateral component cannot be actuated and is
# dropped, leaving v = Kp e_t. Paper gains Kp = 20, Ko = 14. Without feedforward the steady
# along-track lag on a line is v_r / Kp and the steady heading lag on a circle omega_r / Ko.
"""

from __future__ import annotations

from typing import ClassVar

from wmr_drive.core.controllers.base import Controller, Pose
from wmr_drive.core.tracking import TrackingErrors
from wmr_drive.core.trajectories import Reference

__all__ = ["PositionOrientationController"]


class PositionOrientationController(Controller):
    __slots__ = ("_ko", "_kp")

    name: ClassVar[str] = "position_orientation"
    DEFAULT_GAINS: ClassVar[dict[str, float]] = {"Kp": 20.0, "Ko": 14.0}

    def _configure(self) -> None:
        self._kp = self._gains["Kp"]
        self._ko = self._gains["Ko"]

    def _law(
        self,
        dt_s: float,
        pose: Pose,
        ref: Reference,
        errors: TrackingErrors,
        right_angle_rad: float,
        left_angle_rad: float,
        right_speed_rad_s: float,
        left_speed_rad_s: float,
    ) -> tuple[float, float]:
        v = self._kp * errors.along_track_m
        omega = self._ko * errors.heading_rad
        if self.feedforward:
            v += ref.v_m_s
            omega += ref.omega_rad_s
        return self._wheels(v, omega)
