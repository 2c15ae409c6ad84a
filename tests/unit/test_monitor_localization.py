"""`wmr-drive monitor` shows the localization's mode and activity, the probe, a re-acquisition and the
counters that rose since the previous refresh; `--json` carries the same (cli/monitor_localization.py)."""

from __future__ import annotations

import copy
import json
from typing import Any

from wmr_drive.cli.monitor import annotate, render


def status(**loc: Any) -> dict[str, Any]:
    base: dict[str, Any] = {
        "mode": "fused", "source": "fused", "acquiring": False, "probing": False, "lost_reason": None,
        "fixes": {"accepted": 100, "rejected": 0, "too_old": 0, "out_of_range": 0, "before_start": 0},
        "reacquired": 0, "reanchors": 0, "reanchor_m": 0.0, "probes": 0, "probe_failures": 0,
        "clamped": 0, "guard_holds": 0, "failed": 0, "last_fix_age_s": 0.1,
    }
    base.update(loc)
    return {"state": "TRACKING", "localization": base, "counters": {"rejected_fixes": 0, "dropped_fixes": 0}}


def robot(st: dict[str, Any]) -> dict[str, Any]:
    return {"id": "sim1", "alive": True, "status": st, "pose": {"t": 100.0}}


def test_the_counters_that_rose_since_the_last_refresh_are_shown_and_carried_in_json() -> None:
    previous: dict[str, dict[str, int]] = {}
    first = [robot(status())]
    annotate(first, previous)
    assert first[0]["localization"]["risen"] == {}  # the first look compares with nothing
    lost = status(mode="lost", lost_reason="10 fixes rejected in a row",
                  fixes={"accepted": 103, "rejected": 10, "too_old": 0, "out_of_range": 0, "before_start": 0})
    lost["counters"]["rejected_fixes"] = 2
    second = [robot(lost)]
    annotate(second, previous)
    view = second[0]["localization"]
    assert view["activity"] == "reacquiring" and view["mode"] == "lost"
    assert view["risen"] == {"accepted": 3, "rejected": 10, "rejected_fixes": 2}
    text = render(second, 100.0)
    assert "  local   reacquiring (mode lost, pose fused)  [10 fixes rejected in a row]" in text
    assert "rose: accepted +3, rejected +10, rejected_fixes +2" in text
    assert json.loads(json.dumps(second))[0]["localization"]["risen"]["rejected"] == 10  # --json: the same dict
    third = copy.deepcopy(second)
    annotate(third, previous)
    assert third[0]["localization"]["risen"] == {} and "rose: nothing" in render(third, 100.0)


def test_acquiring_the_probe_and_a_reanchored_reacquisition_are_named() -> None:
    acquiring = [robot(status(mode="dead_reckoning", source="odometry", acquiring=True))]
    annotate(acquiring, {})
    assert acquiring[0]["localization"]["activity"] == "acquiring"
    assert "  local   acquiring (mode dead_reckoning, pose odometry)" in render(acquiring, 100.0)
    probing = [robot(status(mode="lost", probing=True, probes=1,
                            lost_reason="probing: 0.3 m straight ahead to find the heading"))]
    annotate(probing, {})
    assert probing[0]["localization"]["probing"] and probing[0]["localization"]["activity"] == "probing"
    assert "[probing: 0.3 m straight ahead to find the heading]" in render(probing, 100.0)
    back = [robot(status(reacquired=1, reanchors=1, reanchor_m=0.512))]
    annotate(back, {"sim1": {"reacquired": 0, "reanchors": 0}})
    text = render(back, 100.0)
    assert "re-acquired 1, re-anchored 1 (last +0.512 m)" in text and "reacquired +1, reanchors +1" in text
    held = [robot(status(mode="lost", lost_reason="3 heading probes failed in a row: holding until cmd/pose"))]
    annotate(held, {})
    assert held[0]["localization"]["activity"] == "holding"


def test_without_localization_there_is_no_localization_view() -> None:
    plain = [robot({"state": "IDLE"})]
    annotate(plain, {})
    assert "localization" not in plain[0] and "  local   " not in render(plain, 100.0)
