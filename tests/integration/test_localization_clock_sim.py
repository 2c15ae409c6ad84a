"""A fix source whose clock is not the robot's, in lock-step through the whole stack, judged on ground truth.

The benchmark's set-up (wmr_drive/tools/bench/calibration_scenarios.py: worn right wheel, fixes 5 Hz /
10 mm / 100 ms +- 20 ms, capture-stamped) on a 6 m diagonal, the simulated source's stamps
`sim.pose_fixes.clock_offset_s` ahead of the robot's clock. With `localization.source_clock:
unsynchronised` (and min_latency_s 0.08, the smallest latency the source has) the run must match
the synchronised source's of the same seed; with `synchronised` a 2 s offset puts every stamp in
the future of the loop: no fix is fused (all counted out_of_range), the worn wheel is never learnt
and the robot drifts off the line as without localization.
"""

from __future__ import annotations

from typing import Any

import pytest

from wmr_drive.tools.bench.calibration import record_run, run_figures, scenario_config
from wmr_drive.tools.bench.calibration_scenarios import WORN_RIGHT, Scenario

LINE = ((0.0, 0.0), (6.0, 6.0))
SHORT_DIAGONAL: dict[str, Any] = {"kind": "line", "start": [0.0, 0.0], "end": [6.0, 6.0], "speed": 0.1}
UNSYNCHRONISED = ("localization.source_clock=unsynchronised", "localization.min_latency_s=0.08")
SEED = 5


def _run(*overrides: str) -> tuple[dict[str, float], Any]:
    s = Scenario("clock", "clock", (*WORN_RIGHT, *overrides), trajectory=SHORT_DIAGONAL, line=LINE)
    cfg = scenario_config(s, SEED)
    trace = record_run(cfg, dict(s.trajectory))
    return run_figures(s, cfg, trace), trace.final


@pytest.fixture(scope="module")
def synchronised() -> tuple[dict[str, float], Any]:
    return _run()


@pytest.mark.parametrize("offset_s", [0.05, 2.0])
def test_an_unsynchronised_source_calibrates_and_tracks_as_a_synchronised_one(
        synchronised: tuple[dict[str, float], Any], offset_s: float) -> None:
    ref, ref_final = synchronised
    got, final = _run(f"sim.pose_fixes.clock_offset_s={offset_s}", *UNSYNCHRONISED)
    assert final.mode == "fused" and final.out_of_range == 0 and final.too_old == 0
    assert abs(final.accepted - ref_final.accepted) <= 1
    # Loop clock minus the source's: -offset, give or take how far the quickest latency seen is above 80 ms.
    assert final.clock_offset_s == pytest.approx(-offset_s, abs=0.003)
    assert final.clock_offset_fixes >= 140  # 30 s of 5 Hz fixes
    # The first fixes are stamped a few ms late (the minimum over few of them is above the floor),
    # which can move the 1 % crossing by seconds; the acceptance bar is what must hold.
    assert got["c_worn_settle_1pct_s"] <= 40.0
    for key in ("c_worn_err_60s", "c_r_err_end", "c_l_err_end"):
        assert abs(got[key] - ref[key]) < 0.001, key  # the same calibration to 0.1 %
    assert got["c_r_err_end"] < 0.005
    assert got["cross_rms_m"] <= max(1.25 * ref["cross_rms_m"], ref["cross_rms_m"] + 0.001)
    assert got["cross_rms_m"] < 0.006
    assert got["cross_max_m"] < 0.020


def test_a_source_two_seconds_ahead_is_never_fused_when_the_clocks_are_taken_as_synchronised() -> None:
    got, final = _run("sim.pose_fixes.clock_offset_s=2.0")
    assert final.accepted == 0 and final.out_of_range > 300 and final.mode == "dead_reckoning"
    assert final.clock_offset_s is None
    assert got["c_r_err_end"] > 0.2  # C_r stays at the nominal 1.0: the worn wheel is never learnt
    assert got["cross_rms_m"] > 0.5  # metres off the line, as without localization
