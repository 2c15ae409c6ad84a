"""The calibration benchmark's scenarios and the acceptance figures they are judged by (issue 14).

Every scenario is config/sim.yaml (the shipped default controller, 100 Hz, 20 ms motor lag,
4096-count encoders) with the robot believing the *nominal* geometry while the simulated truth
is off, the filter at its shipped defaults, random slip noise in the truth (2.5e-5 m: 5 mm per
wheel per metre) and fixes 5 Hz / 10 mm / 100 ms (+-20 ms jitter, capture-stamped, 3 ms off the
control ticks) unless the scenario says otherwise. Judged on ground truth only.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

WORN_M = 0.09  # the paper's worn wheel on a 0.11 m nominal: C = 0.8182
TRACK_M = 0.32 * 1.03  # true half track 3 % wider than believed
DIAGONAL: dict[str, Any] = {"kind": "line", "start": [0.0, 0.0], "end": [10.0, 10.0], "speed": 0.1}
DIAGONAL_LINE = ((0.0, 0.0), (10.0, 10.0))
FIGURE8: dict[str, Any] = {"kind": "figure8", "radius": 1.0, "speed": 0.2, "loops": 2}
SHIFT_AT_S = 60.0  # the frame-shift scenario's shift [s]
FIGURE8_LOOP_S = 4.0 * math.pi * 1.0 / 0.2  # one figure-8 (two circles) [s]

BASE: tuple[str, ...] = (
    "localization.enabled=true",
    "sim.slip_noise_m=2.5e-5",
    "sim.pose_fixes={rate_hz: 5, sigma_xy_m: 0.01, latency_s: 0.1, jitter_s: 0.02, phase_s: 0.003}",
)
WORN_RIGHT = (f"sim.right_wheel_radius_m={WORN_M}",)
# The floor scenarios: the filter starts from the true geometry with (almost) no doubt and no
# random walk, so whatever is left comes from the truth's wheel noise and the fixes' noise alone.
KNOWN_GEOMETRY = (f"robot.right_radius_multiplier={WORN_M / 0.11!r}", "localization.prior_sigma_multiplier=1.0e-6",
                  "localization.prior_sigma_track_fraction=1.0e-6", "localization.multiplier_walk_per_sqrt_m=0",
                  "localization.track_walk_m_per_sqrt_m=0")


def _worn_right(*extra: str) -> tuple[str, ...]:
    return (*WORN_RIGHT, *extra)


@dataclass(frozen=True)
class Check:
    """One acceptance figure: aggregate `metric` over the seeds (max, rms, median) and compare.

    relative_to: a scenario whose same aggregate is the reference (the check is then on the
    ratio, e.g. "within 2x the clean case").
    """

    text: str
    metric: str
    limit: float
    aggregate: str = "max"
    relative_to: str | None = None


@dataclass(frozen=True)
class Scenario:
    name: str
    text: str
    overrides: tuple[str, ...] = ()
    trajectory: Mapping[str, Any] = field(default_factory=lambda: dict(DIAGONAL))
    line: tuple[tuple[float, float], tuple[float, float]] | None = DIAGONAL_LINE
    worn: str = "right"  # the wheel whose C the settle time and the 60 s error are about
    checks: tuple[Check, ...] = ()
    outage_from_s: float | None = None  # fixes stop here: the dead-reckoning window's start
    shift_at_s: float | None = None  # the fixes' frame shifts here (sim.pose_fixes.frame_shift)
    kind: str = "run"  # run | umbmark


def _tracking_checks(worn: str) -> tuple[Check, ...]:
    c = "C_r" if worn == "right" else "C_l"
    return (
        Check(f"{c} within 1 % in <= 40 s, every seed", "c_worn_settle_1pct_s", 40.0),
        Check(f"|{c} - 0.818| < 0.5 % after 60 s", "c_worn_err_60s", 0.005),
        Check("true cross-track RMS <= 5 mm after 30 s", "cross_rms_m", 0.005),
        Check("true cross-track max <= 20 mm after 30 s", "cross_max_m", 0.020),
    )


def _first_fix_checks() -> tuple[Check, ...]:
    return (Check("true cross-track RMS after 10 s <= 1.5x the no-offset case", "cross_rms_10s_m", 1.5, "rms",
                  "worn-R"),
            Check("true cross-track never above 5 cm", "cross_max_all_m", 0.05))


def _within_twice_clean(params: tuple[str, ...] = ("c_r", "c_l")) -> tuple[Check, ...]:
    return tuple(Check(f"{p} error RMS over seeds <= 2x the clean case", f"{p}_err_end", 2.0, "rms", "worn-R")
                 for p in params)


SCENARIOS: tuple[Scenario, ...] = (
    Scenario("worn-R", "right wheel 0.09 m, diagonal", WORN_RIGHT, checks=_tracking_checks("right")),
    Scenario("worn-L", "left wheel 0.09 m, diagonal", (f"sim.left_wheel_radius_m={WORN_M}",), worn="left",
             checks=_tracking_checks("left")),
    Scenario("track-fig8", "true track +3 %, figure-8 (r 1 m, 0.2 m/s, two loops)",
             (f"sim.track_half_width_m={TRACK_M}",), trajectory=FIGURE8, line=None,
             checks=(Check("l_a within 1 % after two loops", "l_a_err_end", 0.01),)),
    Scenario("track-diag", "true track +3 %, diagonal", (f"sim.track_half_width_m={TRACK_M}",),
             checks=(Check("l_a moves less than its prior sigma", "l_a_move_per_prior_sigma", 1.0),)),
    Scenario("outliers", "worn right, 5 % of the fixes 0.5 m off", _worn_right(
        "sim.pose_fixes.outlier_fraction=0.05", "sim.pose_fixes.outlier_m=0.5"), checks=_within_twice_clean()),
    Scenario("slip", "worn right, the right wheel slips 30 % for 2 s at 60 s", _worn_right(
        "sim.faults.slip_events=[{wheel: right, start_s: 60, duration_s: 2, fraction: 0.3}]"),
        checks=_within_twice_clean(("c_r", "c_l", "l_a"))),
    # The filter mis-tuned against the same truth as the clean case: its k_w 4x and 1/4 the truth's.
    Scenario("filter-noise-x4", "worn right, the filter's wheel noise 4x the truth's", _worn_right(
        "localization.wheel_noise_m=1.0e-4"), checks=_within_twice_clean()),
    Scenario("filter-noise-x0.25", "worn right, the filter's wheel noise 1/4 of the truth's", _worn_right(
        "localization.wheel_noise_m=6.25e-6"), checks=_within_twice_clean()),
    # A noisier floor than the filter assumes (the truth's wheel noise 4x the filter's): for
    # information, the estimates' own noise doubles with the truth's sigma whatever the filter does.
    Scenario("truth-noise-x4", "worn right, the truth's wheel noise 4x the filter's", _worn_right(
        "sim.slip_noise_m=1.0e-4")),
    Scenario("outage", "worn right, fixes stop at 60 s (dead reckoning for 8 m)", _worn_right(
        "sim.pose_fixes.stop_s=60"), outage_from_s=60.0,
        checks=(Check("true cross-track RMS over the next 8 m <= 0.2 m", "outage_cross_rms_m", 0.2),)),
    # For information: the same runs with the geometry known exactly (see KNOWN_GEOMETRY).
    Scenario("worn-R-known", "worn right, the filter told the true geometry (the noise floor)",
             (*WORN_RIGHT, *KNOWN_GEOMETRY)),
    Scenario("outage-known", "fixes stop at 60 s, the filter told the true geometry (the noise floor)",
             (*WORN_RIGHT, *KNOWN_GEOMETRY, "sim.pose_fixes.stop_s=60"), outage_from_s=60.0),
    Scenario("latency", "worn right, 200 ms latency, capture-stamped", _worn_right(
        "sim.pose_fixes.latency_s=0.2"), checks=_tracking_checks("right")),
    # An unsynchronised source (its stamps 50 ms ahead of the robot's clock): the offset estimated
    # as the running minimum of arrival - capture; 80 ms is the smallest latency the source has.
    Scenario("clock-offset", "worn right, the source's clock 50 ms ahead, source_clock unsynchronised", _worn_right(
        "sim.pose_fixes.clock_offset_s=0.05", "localization.source_clock=unsynchronised",
        "localization.min_latency_s=0.08"), checks=_tracking_checks("right")),
    # Localization at its edges (issue 26): a misdetected first fix (and the first two), 0.5 m off,
    # must not start the filter away from the robot; a frame shift must not make the robot surge.
    Scenario("first-fix-off", "worn right, the first fix 0.5 m off", _worn_right(
        "sim.pose_fixes.first_offset_m=[0.5, 0]", "sim.pose_fixes.first_offset_count=1"),
        checks=_first_fix_checks()),
    Scenario("first-two-off", "worn right, the first two fixes 0.5 m off", _worn_right(
        "sim.pose_fixes.first_offset_m=[0.5, 0]", "sim.pose_fixes.first_offset_count=2"),
        checks=_first_fix_checks()),
    Scenario("frame-shift", "worn right, the fixes' frame moved 0.3 m along x at 60 s", _worn_right(
        f"sim.pose_fixes.frame_shift={{at_s: {SHIFT_AT_S}, x_m: 0.3}}"), shift_at_s=SHIFT_AT_S, checks=(
        Check("commanded body speed <= path speed + 0.05 m/s from the shift to the path's end",
              "shift_v_over_path_m_s", 0.05),
        Check("commanded body speed never below -1 mm/s (backwards) from the shift to the path's end",
              "shift_backward_m_s", 0.001),
        Check("along-track error, once within 2 cm, stays within 2 cm", "shift_along_after_m", 0.02))),
    Scenario("raw-odometry", "worn right, localization off (today's behaviour, for comparison)", _worn_right(
        "localization.enabled=false")),
    Scenario("umbmark", "calibrate umbmark --from-truth, worn right, from the nominal", WORN_RIGHT, kind="umbmark",
             checks=(Check("all three parameters within 0.5 %", "umbmark_err_max", 0.005),)),
)


def scenario(name: str) -> Scenario:
    for s in SCENARIOS:
        if s.name == name:
            return s
    raise KeyError(f"unknown scenario {name!r}; expected one of {', '.join(s.name for s in SCENARIOS)}")
