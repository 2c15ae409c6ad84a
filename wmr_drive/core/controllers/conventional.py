"""A. The conventional controller (eq. 9): v = K e_t, omega = K e_theta.

# spec: docs/controllers.md §6A. One gain K (paper: 90) on both errors; wheels by §2.
With feedforward the reference (v_r, omega_r) is added to (v, omega). It is the
position-orientation law (eqs. 10-13) with Kp = Ko = K, so it reuses that law.
"""

from __future__ import annotations

from typing import ClassVar

from wmr_drive.core.controllers.position_orientation import PositionOrientationController

__all__ = ["ConventionalController"]


class ConventionalController(PositionOrientationController):
    __slots__ = ()

    name: ClassVar[str] = "conventional"
    DEFAULT_GAINS: ClassVar[dict[str, float]] = {"K": 90.0}

    def _configure(self) -> None:
        self._kp = self._gains["K"]
        self._ko = self._gains["K"]
