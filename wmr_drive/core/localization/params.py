"""The localization's plain parameters (from the `localization` config section and the state file). Pure.

Defaults are the research note's (docs/calibration.md §1.10); units are in the names. The prior
(means and sigmas of C_r, C_l, l_a) is the configured geometry, or the persisted calibration
with its sigma inflated, as the composition root decides.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from wmr_drive.core.localization.ekf import ProcessNoise, chi2_quantile

__all__ = ["SOURCE_CLOCKS", "LocalizationParams", "Prior"]

SOURCE_CLOCKS = ("synchronised", "unsynchronised")


@dataclass(frozen=True, slots=True)
class Prior:
    """Start values and 1-sigma of the parameters: multipliers C_r, C_l [-] and half track l_a [m]."""

    right_radius_multiplier: float
    left_radius_multiplier: float
    track_half_width_m: float
    right_radius_multiplier_sigma: float = 0.15
    left_radius_multiplier_sigma: float = 0.15
    track_half_width_sigma_m: float = 0.016  # 5 % of 0.32 m
    # A calibration loaded from the state file whose *saved* sigmas were below the apply
    # thresholds: the kinematics take these values from the start, and the controller follows the
    # estimator's dead reckoning with them before any fix (a calibrated robot starts calibrated).
    apply_multipliers: bool = False
    apply_track: bool = False

    def __post_init__(self) -> None:
        for name in self.__slots__:
            value = getattr(self, name)
            if isinstance(value, bool):
                continue
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"prior.{name}: expected a finite number > 0, got {value!r}")


GUARD_REFERENCE_INTERVAL_S = 0.2  # guard_probability is per this much time of fixes [s]


@dataclass(frozen=True, slots=True)
class LocalizationParams:
    """Tuning of the estimator and of how its results reach the controller (see docs/calibration.md).

    wheel_radius_m, track_half_width_m: the configured (nominal) R and l_a: C is relative to R,
    the l_a bounds and thresholds are fractions of this l_a.
    """

    wheel_radius_m: float
    track_half_width_m: float
    prior: Prior
    # --- fixes
    lever_arm_m: tuple[float, float] = (0.0, 0.0)  # fix point in the robot frame (forward, left)
    yaw_offset_rad: float = 0.0  # fix heading minus robot heading
    history_s: float = 1.0  # fixes up to this old are applied at their capture time (replay)
    future_tolerance_s: float = 0.05  # a stamp up to this far ahead of the newest tick counts as now
    # --- ingestion (used where fixes arrive, not by the filter)
    latency_s: float = 0.1  # a fix without a capture stamp is stamped at arrival minus this
    default_std_xy_m: float = 0.01  # when a fix gives no std_xy_m
    default_std_theta_rad: float | None = None  # when a fix gives theta without std; None: heading ignored
    # --- the source's clock (calibration.md §1.7 "Clocks"; clock.ClockOffset)
    source_clock: str = "synchronised"  # synchronised (stamps are on the robot's clock) | unsynchronised
    min_latency_s: float = 0.0  # unsynchronised: the smallest transport latency expected [s]
    clock_window_s: float = 30.0  # unsynchronised: the offset is the minimum over this window [s]
    # --- process noise
    wheel_noise_m: float = 2.5e-5  # k_w: wheel travel variance per metre rolled [m^2/m]
    wheel_noise_floor_m: float = 1.0e-5  # s0, a numerical floor per tick
    multiplier_walk_per_sqrt_m: float = 3.0e-4
    track_walk_m_per_sqrt_m: float = 3.0e-4
    initial_sigma_theta_rad: float = 0.05  # heading sigma when the source gives no heading
    # --- gating, guard, excitation rules
    gate_probability: float = 0.999
    guard_probability: float = 0.99
    guard_hold_s: float = 3.0
    guard_boost_m: float = 0.02
    guard_boost_rad: float = 0.03
    guard_off_after_init_s: float = 20.0
    turn_window_s: float = 1.0  # l_a is updated only if the heading changed over this window ...
    min_turn_rad: float = 0.05  # ... by more than this
    freeze_below_travel_m: float = 0.005  # no parameter update if the wheels rolled less ...
    # ... over the freeze_window_s before the fix [s]: a window of time, not "since the previous
    # fix", so that a fast source (mocap at 100 Hz: 1 mm between fixes at 0.1 m/s) still teaches.
    freeze_window_s: float = 0.2
    multiplier_bounds: tuple[float, float] = (0.6, 1.4)
    track_bounds_fraction: tuple[float, float] = (0.8, 1.25)
    # --- modes
    fused_timeout_s: float = 1.0  # fused while a fix was accepted within this; then dead_reckoning
    lost_after_rejects: int = 10
    reacquire_fixes: int = 3  # consistent fixes averaged to re-initialise after `lost`
    initial_fixes: int = 3  # consistent fixes the first pose comes from (1: the first fix, unchecked)
    probe_distance_m: float = 0.3  # heading-less fixes: straight probe before resuming (0: none)
    probe_speed_m_s: float = 0.1
    # --- what reaches the controller
    apply_max_sigma_multiplier: float = 0.005  # C_r, C_l used by the kinematics below this sigma
    apply_max_sigma_track_fraction: float = 0.02  # l_a used below this sigma (fraction of l_a)
    apply_period_s: float = 1.0  # the target geometry is re-evaluated at most this often
    apply_max_step_per_s: float = 0.01  # applied C moves at most this much per second (l_a: x l_a)
    max_correction_m_per_s: float = 0.5  # a fused-pose jump reaches the controller at most this fast
    max_correction_rad_per_s: float = 0.87
    reanchor: bool = True  # after a re-acquisition the reference is re-anchored along its path (reanchor.py)
    reanchor_lateral_fraction: float = 0.15  # ... and the jump across it absorbed at this x the path speed
    reanchor_lateral_max_s: float = 15.0  # ... or faster, to be absorbed within this [s]

    def __post_init__(self) -> None:
        for name in ("wheel_radius_m", "track_half_width_m", "history_s", "guard_hold_s", "turn_window_s",
                     "fused_timeout_s", "apply_period_s", "apply_max_step_per_s", "max_correction_m_per_s",
                     "max_correction_rad_per_s", "default_std_xy_m", "apply_max_sigma_multiplier",
                     "apply_max_sigma_track_fraction", "reanchor_lateral_fraction",
                     "reanchor_lateral_max_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"localization.{name}: expected a finite number > 0, got {value!r}")
        if not 0.0 < self.guard_probability < self.gate_probability < 1.0:
            raise ValueError("localization: expected 0 < guard_probability < gate_probability < 1")
        lo, hi = self.multiplier_bounds
        if not 0.0 < lo < hi:
            raise ValueError(f"localization.multiplier_bounds: expected 0 < low < high, got {self.multiplier_bounds}")
        lo, hi = self.track_bounds_fraction
        if not 0.0 < lo < hi:
            raise ValueError(f"localization.track_bounds_fraction: expected 0 < low < high, got {lo, hi}")
        if self.source_clock not in SOURCE_CLOCKS:
            raise ValueError(f"localization.source_clock: expected one of {SOURCE_CLOCKS}, got {self.source_clock!r}")
        if not (math.isfinite(self.min_latency_s) and self.min_latency_s >= 0.0
                and math.isfinite(self.clock_window_s) and self.clock_window_s > 0.0):
            raise ValueError("localization: expected min_latency_s >= 0 and clock_window_s > 0")
        if self.lost_after_rejects < 1 or self.reacquire_fixes < 1 or self.initial_fixes < 1:
            raise ValueError("localization: lost_after_rejects, reacquire_fixes and initial_fixes must be >= 1")
        if not (0.0 <= self.probe_distance_m < math.inf and 0.0 < self.probe_speed_m_s < math.inf):
            raise ValueError("localization: expected probe_distance_m >= 0 and probe_speed_m_s > 0")

    @property
    def noise(self) -> ProcessNoise:
        return ProcessNoise(self.wheel_noise_m, self.wheel_noise_floor_m, self.multiplier_walk_per_sqrt_m,
                            self.track_walk_m_per_sqrt_m)

    def gate(self, dof: int) -> float:
        """The chi-square acceptance threshold for a fix with dof components."""
        return chi2_quantile(self.gate_probability, dof)

    def guard_threshold(self, dof: int, interval_s: float = GUARD_REFERENCE_INTERVAL_S) -> float:
        """The guard's d2 threshold for a fix interval_s [s] after the previous one.

        guard_probability is per GUARD_REFERENCE_INTERVAL_S of fixes (0.2 s: 5 Hz, the fix rate the
        defaults were tuned at): a faster source gets a proportionally smaller false-alarm
        probability per fix, so that the guard fires as rarely per second at 100 Hz as at 5 Hz
        instead of 20 times as often (each false alarm freezes the parameters for guard_hold_s).
        """
        share = min(max(interval_s, 1e-3), GUARD_REFERENCE_INTERVAL_S) / GUARD_REFERENCE_INTERVAL_S
        return chi2_quantile(1.0 - (1.0 - self.guard_probability) * share, dof)

    @property
    def track_bounds_m(self) -> tuple[float, float]:
        lo, hi = self.track_bounds_fraction
        return (lo * self.track_half_width_m, hi * self.track_half_width_m)
