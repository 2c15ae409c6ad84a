"""Issue 26's acceptance, lock-step, judged on ground truth (docs/localization.md, decisions 4 and 15).

The calibration benchmark's diagonal (a straight line at 0.1 m/s), worn right wheel 0.09 m, fixes
5 Hz / 10 mm, `sim.seed: 7` (the benchmark's scenarios first-fix-off, first-two-off, frame-shift
over its 20 seeds: `wmr-drive bench --calibration`, figures in docs/calibration.md).
"""

from __future__ import annotations

import dataclasses
from functools import cache

import pytest

from wmr_drive.tools.bench.calibration import run_scenario
from wmr_drive.tools.bench.calibration_scenarios import scenario

SEED = 7


@cache
def _figures(name: str, *extra: str) -> dict[str, float]:
    s = scenario(name)
    if extra:
        s = dataclasses.replace(s, overrides=(*s.overrides, *extra))
    return run_scenario(s, [SEED])[0]


@pytest.mark.parametrize("name", ["first-fix-off", "first-two-off"])
def test_a_misdetected_first_fix_or_two_do_not_start_the_filter_away_from_the_robot(name: str) -> None:
    clean, off = _figures("worn-R"), _figures(name)
    # The truth's cross-track RMS after 10 s within 1.5x the same run without the offset, never above 5 cm.
    assert off["cross_rms_10s_m"] <= 1.5 * clean["cross_rms_10s_m"]
    assert off["cross_max_all_m"] <= 0.05
    assert off["rejected"] <= clean["rejected"] + 1  # the filter did not start 0.5 m off and reject the truth


def test_with_the_first_fix_unchecked_a_misdetected_one_starts_the_filter_off_the_robot() -> None:
    off = _figures("first-fix-off", "localization.initial_fixes=1")
    assert off["rejected"] >= 10  # every true fix after it rejected: lost
    assert off["cross_max_all_m"] > 0.05 or off["cross_rms_10s_m"] > 1.5 * _figures("worn-R")["cross_rms_10s_m"]


def test_after_a_frame_shift_the_robot_neither_surges_nor_backs_and_the_along_track_error_stays_small() -> None:
    f = _figures("frame-shift")
    assert f["rejected"] >= 10  # the shift was noticed: lost, then re-acquired in the new frame
    # From 60 s to the reference's final deceleration (at the end the controller settles its last mm).
    assert f["shift_v_over_path_m_s"] <= 0.05  # commanded body speed <= path speed + 0.05 m/s
    assert f["shift_backward_m_s"] <= 0.001  # and never backwards
    assert f["shift_within_after_s"] < 15.0 and f["shift_along_after_m"] <= 0.02  # once within 2 cm, stays


def test_without_reanchoring_the_jump_is_chased_along_the_path() -> None:
    f = _figures("frame-shift", "localization.reanchor=false")
    assert f["shift_v_over_path_m_s"] > 0.05 or f["shift_backward_m_s"] > 0.001 or f["shift_along_after_m"] > 0.02
