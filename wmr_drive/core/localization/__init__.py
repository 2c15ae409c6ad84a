"""Localization from external pose fixes with online calibration of the odometry. Pure.

The augmented-state EKF of docs/calibration.md: state [x, y, theta, C_r, C_l, l_a], predicted
each control tick from the encoder increments, corrected by pose fixes applied at their capture
time (history buffer and replay), with a chi-square gate, a guard against transients, bounds on
the parameters and the modes fused / dead_reckoning / lost. Modules: fix (the PoseFix value),
ekf (the arithmetic), history (ticks and applied fixes), estimator (gate, guard, modes),
probe (the heading probe after a loss), localizer (what reaches the controller), params
(tuning and prior), clock (the clock offset of a source that is not synchronised with the robot).
"""

from __future__ import annotations

from wmr_drive.core.localization.estimator import MODES, Estimator
from wmr_drive.core.localization.fix import PoseFix
from wmr_drive.core.localization.localizer import LocalizationStatus, Localizer
from wmr_drive.core.localization.params import LocalizationParams, Prior

__all__ = ["MODES", "Estimator", "LocalizationParams", "LocalizationStatus", "Localizer", "PoseFix", "Prior"]
