"""A fix captured at or before the estimator's first tick, the robot not having moved: applied, not too old.

Every clean lock-step run reported `too_old: 1`: the simulated source's capture at t = 0 is the
instant of the history's anchor (the first wheel reading, zero travel), and a fix needed a tick
strictly before it. With no travel since the anchor the pose at the capture is the anchor's.
(`status.counters.rejected_fixes` from the start: tests/system/test_sim_fixes_run.py.)
"""

from __future__ import annotations

from pathlib import Path

from tests.unit.synthetic_drive import params
from wmr_drive.cli.app import simulate
from wmr_drive.config import load
from wmr_drive.core.localization import Estimator, PoseFix

REPO = Path(__file__).resolve().parents[2]


def _anchored(ticks: int, travel_m: float = 0.0) -> Estimator:
    est = Estimator(params(initial_fixes=1), (0.0, 0.0, 0.0))  # one fix starts it: its instant is tested
    for k in range(ticks):  # the anchor at t = 0 (no travel), then 10 ms ticks
        est.predict(0.01 * k, 0.0 if k == 0 else travel_m, 0.0 if k == 0 else travel_m)
    return est


def test_a_fix_captured_at_the_anchor_initialises_the_filter() -> None:
    est = _anchored(11)
    assert est.apply_fix(PoseFix(0.02, -0.01, None, 0.0, 0.01, None)) == "initialized"
    assert est.counters["too_old"] == 0 and est.initialized
    assert abs(est.x[0] - 0.02) < 1e-9 and abs(est.x[1] + 0.01) < 1e-9  # parked: the pose is the fix's


def test_a_fix_captured_just_before_the_first_reading_of_a_parked_robot_is_applied_too() -> None:
    est = _anchored(11)
    assert est.apply_fix(PoseFix(0.0, 0.0, None, -0.05, 0.01, None)) == "initialized"
    assert est.counters["too_old"] == 0


def test_a_fix_older_than_history_is_too_old_and_one_racing_the_first_reading_counts_as_start_up() -> None:
    moving = _anchored(11, travel_m=0.001)  # rolling after the anchor: before it, the robot stood still
    assert moving.apply_fix(PoseFix(0.0, 0.0, None, -0.05, 0.01, None)) == "initialized"
    early = _anchored(11)  # captured 1.4 s before the first reading: sent while the daemon started
    assert early.apply_fix(PoseFix(0.0, 0.0, None, 0.1 - 1.5, 0.01, None)) == "before_start"
    stale = _anchored(400)  # 4 s of readings: the first is forgotten, a 1.5 s old fix is late
    assert stale.history.trimmed
    assert stale.apply_fix(PoseFix(0.0, 0.0, None, 3.99 - 1.5, 0.01, None)) == "too_old"  # > history_s old
    none = _anchored(0)  # before the first wheel reading: dropped, counted apart (start-up, not late)
    assert none.apply_fix(PoseFix(0.0, 0.0, None, 0.0, 0.01, None)) == "before_start"
    assert (none.counters["before_start"], none.counters["too_old"]) == (1, 0)
    alone = _anchored(1)  # only the anchor: nothing to replay over yet, a start-up race in real time
    assert alone.apply_fix(PoseFix(0.0, 0.0, None, 0.0, 0.01, None)) == "before_start"
    assert (stale.counters["too_old"], alone.counters["too_old"], alone.counters["before_start"]) == (1, 0, 1)


def test_a_clean_lockstep_run_counts_no_fix_too_old() -> None:
    cfg = load(REPO / "config" / "sim.yaml", ["localization.enabled=true",
                                              "sim.pose_fixes={rate_hz: 5, sigma_xy_m: 0.01, latency_s: 0.1}"])
    summary = simulate(cfg, {"kind": "line", "start": [0, 0], "end": [1, 0], "speed": 0.2}, 2.0)
    fixes = summary["localization"]["fixes"]
    # The t = 0 capture is applied too (not too old): it is one of the three that give the first pose.
    assert fixes["too_old"] == 0 and fixes["accepted"] >= 7


def test_a_second_start_up_fix_after_the_first_initialised_the_filter_counts_as_start_up() -> None:
    # Real time under load: two fixes captured before the first wheel reading arrive a few cycles in;
    # the first initialises at the anchor, the second (older than that epoch) is start-up, not late.
    est = _anchored(6, travel_m=0.001)
    assert est.apply_fix(PoseFix(0.0, 0.0, None, -0.01, 0.01, None)) == "initialized"
    assert est.apply_fix(PoseFix(0.0, 0.0, None, -0.02, 0.01, None)) == "before_start"
    assert (est.counters["too_old"], est.counters["before_start"]) == (0, 1)
    later = _anchored(30)  # initialised well after the anchor: a fix older than that is too old
    assert later.apply_fix(PoseFix(0.0, 0.0, None, 0.2, 0.01, None)) == "initialized"
    assert later.apply_fix(PoseFix(0.0, 0.0, None, 0.1, 0.01, None)) == "too_old"
    assert later.apply_fix(PoseFix(0.0, 0.0, None, -0.1, 0.01, None)) == "too_old"
