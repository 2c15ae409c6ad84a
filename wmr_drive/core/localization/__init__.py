"""Localization from external pose fixes with online calibration of the odometry. Pure.

The augmented-state EKF of docs/calibration.md: state [x, y, theta, C_r, C_l, l_a], predicted
each control tick from the encoder increments, corrected by pose fixes applied at their capture
time (history buffer and replay), with a chi-square gate, a guard against transients, bounds on
the parameters and the modes fused / dead_reckoning / lost.
"""

from __future__ import annotations

from wmr_drive.core.localization.fix import PoseFix

__all__ = ["PoseFix"]
