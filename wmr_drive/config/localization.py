"""The `localization` config section: external pose fixes and online calibration (issue 14).

Off by default: with `enabled: false` the daemon behaves exactly as without the section. The
meaning of each key and the defaults' origin: docs/calibration.md (the research note's §1.10)
and docs/localization.md ("In short"). Units are in the names.
"""

from __future__ import annotations

from typing import Annotated, Literal

import msgspec

from wmr_drive.config.base import Section as _Section
from wmr_drive.config.base import doc

__all__ = ["LocalizationConfig"]

_Positive = Annotated[float, msgspec.Meta(gt=0.0, le=1.0e3)]
_Small = Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
_Fraction = Annotated[float, msgspec.Meta(gt=0.0, le=1.0)]
_Probability = Annotated[float, msgspec.Meta(gt=0.5, lt=1.0)]
_Seconds = Annotated[float, msgspec.Meta(ge=0.0, le=3600.0)]
_PositiveSeconds = Annotated[float, msgspec.Meta(gt=0.0, le=3600.0)]
_Length = Annotated[float, msgspec.Meta(ge=-100.0, le=100.0)]


class LocalizationConfig(_Section, frozen=True):
    enabled: Annotated[bool, doc(
        "take external pose fixes on <prefix>/fix and calibrate the geometry online (off: as without the "
        "section)")] = False
    # --- the fixes (`<prefix>/fix`, JSON; see docs/localization.md)
    latency_s: Annotated[_Seconds, doc("a fix without t_capture_s is stamped at arrival minus this")] = 0.1
    fix_std_xy_m: Annotated[_Positive, doc("1-sigma position noise of a fix that gives no std_xy_m")] = 0.01
    fix_std_theta_rad: Annotated[_Positive | None, doc(
        "heading noise when a fix gives none; null: ignore its heading")] = None
    lever_arm_m: Annotated[tuple[_Length, _Length], doc("fix point in the robot frame: forward, left")] = (0.0, 0.0)
    yaw_offset_rad: Annotated[float, msgspec.Meta(ge=-3.15, le=3.15), doc("fix heading minus robot heading")] = 0.0
    history_s: Annotated[float, msgspec.Meta(gt=0.0, le=10.0), doc("older fixes are dropped (too_old)")] = 1.0
    source_clock: Annotated[Literal["synchronised", "unsynchronised"], doc(
        "the source's t_capture_s: on a clock synchronised with the robot's, or on its own (offset estimated)",
    )] = "synchronised"
    min_latency_s: Annotated[float, msgspec.Meta(ge=0.0, le=10.0), doc(
        "unsynchronised source: the least capture-to-arrival delay assumed")] = 0.0
    clock_window_s: Annotated[float, msgspec.Meta(gt=0.0, le=3600.0), doc(
        "unsynchronised source: the window over which its clock offset is estimated")] = 30.0
    # --- the filter
    wheel_noise_m: Annotated[float, msgspec.Meta(ge=0.0, le=1.0), doc(
        "k_w: variance of each wheel's travel per metre rolled")] = 2.5e-5
    multiplier_walk_per_sqrt_m: Annotated[_Small, doc("random walk of C_r, C_l per sqrt(metre)")] = 3.0e-4
    track_walk_m_per_sqrt_m: Annotated[_Small, doc("random walk of l_a [m] per sqrt(metre)")] = 3.0e-4
    prior_sigma_multiplier: Annotated[float, msgspec.Meta(gt=0.0, le=1.0), doc(
        "C_r, C_l: prior sigma without a state file")] = 0.15
    prior_sigma_track_fraction: Annotated[float, msgspec.Meta(gt=0.0, le=1.0), doc(
        "l_a: prior sigma without a state file, as a fraction of l_a")] = 0.05
    initial_sigma_theta_rad: Annotated[float, msgspec.Meta(gt=0.0, le=3.2), doc(
        "initial heading sigma for sources that give no heading")] = 0.05
    gate_probability: Annotated[_Probability, doc("chi-square gate")] = 0.999
    guard_probability: Annotated[_Probability, doc("transient guard threshold")] = 0.99
    guard_hold_s: Annotated[_PositiveSeconds, doc("parameters frozen this long after a large innovation")] = 3.0
    guard_off_after_init_s: Annotated[_Seconds, doc(
        "the transient guard is off this long after the filter starts")] = 20.0
    min_turn_rad: Annotated[float, msgspec.Meta(ge=0.0, le=10.0), doc(
        "l_a is learnt only when the robot turned at least this much within turn_window_s")] = 0.05
    turn_window_s: Annotated[_PositiveSeconds, doc("the window of min_turn_rad")] = 1.0
    freeze_below_travel_m: Annotated[float, msgspec.Meta(ge=0.0, le=10.0), doc(
        "parked: no parameter update if the wheels rolled less than this within freeze_window_s")] = 0.005
    freeze_window_s: Annotated[float, msgspec.Meta(gt=0.0, le=10.0), doc("the window of freeze_below_travel_m")] = 0.2
    multiplier_bounds: Annotated[tuple[_Positive, _Positive], doc(
        "the estimates of C_r, C_l are clamped to [low, high] (holding robot.*_radius_multiplier)")] = (0.6, 1.4)
    track_bounds_fraction: Annotated[tuple[_Positive, _Positive], doc(
        "the estimate of l_a is clamped to [low, high] x robot.track_half_width_m")] = (0.8, 1.25)
    fused_timeout_s: Annotated[_PositiveSeconds, doc("fused while a fix was accepted within this")] = 1.0
    lost_after_rejects: Annotated[int, msgspec.Meta(ge=1, le=1000), doc(
        "this many rejected fixes in a row: lost (the pose falls back to odometry)")] = 10
    reacquire_fixes: Annotated[int, msgspec.Meta(ge=1, le=100), doc(
        "this many accepted fixes in a row after lost: fused again")] = 3
    initial_fixes: Annotated[int, msgspec.Meta(ge=1, le=100), doc(
        "agreeing fixes for the first pose; 1: unchecked")] = 3
    probe_distance_m: Annotated[float, msgspec.Meta(ge=0.0, le=10.0), doc("heading probe after lost; 0: none")] = 0.3
    probe_speed_m_s: Annotated[float, msgspec.Meta(gt=0.0, le=2.0), doc("speed of the heading probe")] = 0.1
    # --- what reaches the controller
    apply_max_sigma_multiplier: Annotated[_Fraction, doc(
        "the kinematics take C_r, C_l once their sigma is below this")] = 0.005
    apply_max_sigma_track_fraction: Annotated[_Fraction, doc(
        "the kinematics take l_a once its sigma is below this (fraction of l_a)")] = 0.02
    apply_period_s: Annotated[_PositiveSeconds, doc("the applied geometry's target changes at most this often")] = 1.0
    apply_max_step_per_s: Annotated[float, msgspec.Meta(gt=0.0, le=1.0), doc("rate limit (fraction per s)")] = 0.01
    max_correction_m_per_s: Annotated[_Positive, doc(
        "a fused-pose jump reaches the controller at most this fast")] = 0.5
    max_correction_rad_per_s: Annotated[_Positive, doc(
        "a fused-heading jump reaches the controller at most this fast")] = 0.87
    reanchor: Annotated[bool, doc("after a re-acquisition, re-anchor the reference along its path (no surge)")] = True
    reanchor_lateral_fraction: Annotated[float, msgspec.Meta(gt=0.0, le=1.0), doc(
        "after a re-acquisition, the lateral offset is absorbed at this fraction of the path speed")] = 0.15
    reanchor_lateral_max_s: Annotated[_PositiveSeconds, doc("or faster, so that it is absorbed within this")] = 15.0
    # --- persistence (`run`; `simulate` only with --state-file)
    state_file: Annotated[str | None, doc(
        "where the calibration is saved; default: $STATE_DIRECTORY or "
        "$XDG_STATE_HOME/wmr-drive/<robot.id>/calibration.json")] = None
    save_period_s: Annotated[_PositiveSeconds, doc("also written on stop")] = 300.0
    prior_inflation: Annotated[float, msgspec.Meta(ge=1.0, le=100.0), doc(
        "a loaded calibration's sigmas are multiplied by this")] = 2.0
    prior_min_sigma_multiplier: Annotated[_Small, doc("and are at least this (l_a: this fraction of l_a)")] = 0.01

    def __post_init__(self) -> None:
        # Rules within the section (msgspec reports them as `localization.<key>: ...`); the rule
        # against robot.*_radius_multiplier is wmr_drive.config.check_localization.
        lo, hi = self.multiplier_bounds
        if not lo < hi:
            raise ValueError(f"multiplier_bounds: expected [low, high] with low < high, got {[lo, hi]}")
        lo, hi = self.track_bounds_fraction
        if not (lo < hi and lo <= 1.0 <= hi):
            raise ValueError(f"track_bounds_fraction: expected [low, high] with low <= 1.0 <= high and low < high "
                             f"(fractions of robot.track_half_width_m, which must lie inside), got {[lo, hi]}")
        if not self.guard_probability < self.gate_probability:
            raise ValueError(f"guard_probability: expected less than gate_probability ({self.gate_probability}), "
                             f"got {self.guard_probability}")
