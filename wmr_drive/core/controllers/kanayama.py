"""K. Kanayama et al. (1990) tracking law, the paper's ref. [4] family.

# spec: docs/controllers.md §6K.
#   v = v_r cos e_theta + Kx e_t,   omega = omega_r + v_r (Ky e_n + Ktheta sin e_theta)
# Defaults Kx = 5 [1/s], Ky = 100 [1/m^2], Ktheta = 20 [1/m] (good at 0.1 m/s: the linearised
# lateral loop has natural frequency v_r sqrt(Ky) = 1 rad/s and damping Ktheta / (2 sqrt(Ky)) = 1).
# Feed-forward is part of the law, so the `feedforward` option changes nothing here (adding
# v_r, omega_r again would double it). With v_r = 0 (hold) only e_t is corrected.
"""

from __future__ import annotations

import math
from typing import ClassVar

from wmr_drive.core.controllers.base import Controller, Pose
from wmr_drive.core.tracking import TrackingErrors
from wmr_drive.core.trajectories import Reference

__all__ = ["KanayamaController"]


class KanayamaController(Controller):
    __slots__ = ("_kth", "_kx", "_ky")

    name: ClassVar[str] = "kanayama"
    DEFAULT_GAINS: ClassVar[dict[str, float]] = {"Kx": 5.0, "Ky": 100.0, "Ktheta": 20.0}

    def _configure(self) -> None:
        self._kx = self._gains["Kx"]
        self._ky = self._gains["Ky"]
        self._kth = self._gains["Ktheta"]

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
        e_th = errors.heading_rad
        v_r = ref.v_m_s
        v = v_r * math.cos(e_th) + self._kx * errors.along_track_m
        omega = ref.omega_rad_s + v_r * (self._ky * errors.cross_track_m + self._kth * math.sin(e_th))
        return self._wheels(v, omega)
