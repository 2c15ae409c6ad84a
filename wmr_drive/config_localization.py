"""The `localization` config section: external pose fixes and online calibration (issue 14).

Off by default: with `enabled: false` the daemon behaves exactly as without the section. The
meaning of each key and the defaults' origin: docs/calibration.md (the research note's §1.10)
and the README's "Localization and online calibration". Units are in the names.
"""

from __future__ import annotations

from typing import Annotated, Literal

import msgspec

from wmr_drive.config_base import Section as _Section

__all__ = ["LocalizationConfig"]

_Positive = Annotated[float, msgspec.Meta(gt=0.0, le=1.0e3)]
_Small = Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
_Fraction = Annotated[float, msgspec.Meta(gt=0.0, le=1.0)]
_Probability = Annotated[float, msgspec.Meta(gt=0.5, lt=1.0)]
_Seconds = Annotated[float, msgspec.Meta(ge=0.0, le=3600.0, description="s")]
_PositiveSeconds = Annotated[float, msgspec.Meta(gt=0.0, le=3600.0, description="s")]
_Length = Annotated[float, msgspec.Meta(ge=-100.0, le=100.0, description="m")]


class LocalizationConfig(_Section, frozen=True):
    enabled: bool = False
    # --- the fixes (`<prefix>/fix`, JSON; see the README)
    latency_s: _Seconds = 0.1  # a fix without t_capture_s is stamped at arrival minus this
    fix_std_xy_m: _Positive = 0.01  # 1-sigma position noise of a fix that gives no std_xy_m
    fix_std_theta_rad: _Positive | None = None  # heading noise when a fix gives none; null: ignore its heading
    lever_arm_m: tuple[_Length, _Length] = (0.0, 0.0)  # fix point in the robot frame: forward, left
    yaw_offset_rad: Annotated[float, msgspec.Meta(ge=-3.15, le=3.15)] = 0.0  # fix heading minus robot heading
    history_s: Annotated[float, msgspec.Meta(gt=0.0, le=10.0)] = 1.0  # older fixes are dropped (too_old)
    # the source's t_capture_s: on a clock synchronised with the robot's, or on its own (offset estimated)
    source_clock: Literal["synchronised", "unsynchronised"] = "synchronised"
    min_latency_s: Annotated[float, msgspec.Meta(ge=0.0, le=10.0, description="s")] = 0.0  # unsynchronised
    clock_window_s: Annotated[float, msgspec.Meta(gt=0.0, le=3600.0, description="s")] = 30.0  # unsynchronised
    # --- the filter
    wheel_noise_m: Annotated[float, msgspec.Meta(ge=0.0, le=1.0)] = 2.5e-5  # k_w: variance per metre rolled
    multiplier_walk_per_sqrt_m: _Small = 3.0e-4  # random walk of C_r, C_l per sqrt(metre)
    track_walk_m_per_sqrt_m: _Small = 3.0e-4  # random walk of l_a [m] per sqrt(metre)
    prior_sigma_multiplier: Annotated[float, msgspec.Meta(gt=0.0, le=1.0)] = 0.15  # C_r, C_l without a state file
    prior_sigma_track_fraction: Annotated[float, msgspec.Meta(gt=0.0, le=1.0)] = 0.05  # l_a, fraction
    initial_sigma_theta_rad: Annotated[float, msgspec.Meta(gt=0.0, le=3.2)] = 0.05  # heading-less sources
    gate_probability: _Probability = 0.999  # chi-square gate
    guard_probability: _Probability = 0.99  # transient guard threshold
    guard_hold_s: _PositiveSeconds = 3.0  # parameters frozen this long after a large innovation
    guard_off_after_init_s: _Seconds = 20.0
    min_turn_rad: Annotated[float, msgspec.Meta(ge=0.0, le=10.0)] = 0.05  # l_a learnt only when turning ...
    turn_window_s: _PositiveSeconds = 1.0  # ... this much over this window
    freeze_below_travel_m: Annotated[float, msgspec.Meta(ge=0.0, le=10.0)] = 0.005  # parked: no parameter update ...
    freeze_window_s: Annotated[float, msgspec.Meta(gt=0.0, le=10.0)] = 0.2  # ... if the wheels rolled less in this
    multiplier_bounds: tuple[_Positive, _Positive] = (0.6, 1.4)
    track_bounds_fraction: tuple[_Positive, _Positive] = (0.8, 1.25)
    fused_timeout_s: _PositiveSeconds = 1.0  # fused while a fix was accepted within this
    lost_after_rejects: Annotated[int, msgspec.Meta(ge=1, le=1000)] = 10
    reacquire_fixes: Annotated[int, msgspec.Meta(ge=1, le=100)] = 3
    initial_fixes: Annotated[int, msgspec.Meta(ge=1, le=100)] = 3  # agreeing fixes for the first pose; 1: unchecked
    probe_distance_m: Annotated[float, msgspec.Meta(ge=0.0, le=10.0)] = 0.3  # heading probe after lost; 0: none
    probe_speed_m_s: Annotated[float, msgspec.Meta(gt=0.0, le=2.0)] = 0.1
    # --- what reaches the controller
    apply_max_sigma_multiplier: _Fraction = 0.005  # the kinematics take C_r, C_l below this sigma
    apply_max_sigma_track_fraction: _Fraction = 0.02  # and l_a below this sigma (fraction of l_a)
    apply_period_s: _PositiveSeconds = 1.0  # the applied geometry's target changes at most this often
    apply_max_step_per_s: Annotated[float, msgspec.Meta(gt=0.0, le=1.0)] = 0.01  # rate limit (fraction per s)
    max_correction_m_per_s: _Positive = 0.5  # a fused-pose jump reaches the controller at most this fast
    max_correction_rad_per_s: _Positive = 0.87
    reanchor: bool = True  # after a re-acquisition, re-anchor the reference along its path (no surge)
    reanchor_lateral_fraction: Annotated[float, msgspec.Meta(gt=0.0, le=1.0)] = 0.15  # across: x path speed
    reanchor_lateral_max_s: _PositiveSeconds = 15.0  # ... or faster, to be absorbed within this
    # --- persistence (`run`; `simulate` only with --state-file)
    state_file: str | None = None  # default: $STATE_DIRECTORY or $XDG_STATE_HOME/wmr-drive/<robot.id>/calibration.json
    save_period_s: _PositiveSeconds = 300.0  # also written on stop
    prior_inflation: Annotated[float, msgspec.Meta(ge=1.0, le=100.0)] = 2.0  # loaded sigma x this ...
    prior_min_sigma_multiplier: _Small = 0.01  # ... and at least this (l_a: this fraction of l_a)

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
