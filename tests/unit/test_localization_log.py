"""The localization's log lines (runtime/localization_log.py): on changes only, rate-limited per counter.

A fake status stream (LocalizationStatus values as the control thread publishes them) and a
lock-step run whose statuses are handed to the reporter once a second of robot time, as the
supervising thread of `run` does.
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path
from typing import Any

import pytest

from wmr_drive.cli.app import simulate
from wmr_drive.config import load
from wmr_drive.core.localization import LocalizationStatus
from wmr_drive.runtime.localization_log import COUNTER_LINES, LocalizationReporter

REPO = Path(__file__).resolve().parents[2]


def fake_status(**changes: Any) -> LocalizationStatus:
    base = LocalizationStatus(
        mode="dead_reckoning", source="odometry", right_radius_multiplier=1.0, right_radius_multiplier_sigma=0.15,
        left_radius_multiplier=1.0, left_radius_multiplier_sigma=0.15, track_half_width_m=0.32,
        track_half_width_sigma_m=0.016, applied_right_radius_multiplier=1.0, applied_left_radius_multiplier=1.0,
        applied_track_half_width_m=0.32, nis_per_dof=float("nan"), nis_per_dof_recent=float("nan"), accepted=0,
        rejected=0, too_old=0, out_of_range=0, clamped=0, reacquired=0, guard_holds=0, failed=0,
        last_fix_age_s=None, distance_m=0.0, distance_since_fix_m=0.0)
    return dataclasses.replace(base, **changes)


def _messages(caplog: pytest.LogCaptureFixture) -> list[tuple[int, str]]:
    out = [(r.levelno, r.getMessage()) for r in caplog.records if r.getMessage().startswith("localization:")]
    caplog.clear()
    return out


def test_an_unchanged_status_logs_nothing_however_often_it_is_looked_at(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.DEBUG, logger="wmr_drive")
    rep = LocalizationReporter()
    for i in range(1000):
        rep.report(fake_status(), float(i))
    rep.report(None, 1000.0)
    steady = fake_status(mode="fused", accepted=5, last_fix_age_s=0.1)
    rep.report(steady, 1001.0)
    assert len(_messages(caplog)) == 1
    for i in range(100):
        rep.report(dataclasses.replace(steady, accepted=5 + i, guard_holds=i), 1002.0 + i)
    assert _messages(caplog) == []  # more accepted fixes and guard holds are not trouble


def test_every_mode_change_is_one_line_naming_both_modes(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.DEBUG, logger="wmr_drive")
    rep = LocalizationReporter()
    stream = [
        fake_status(mode="fused", accepted=1, last_fix_age_s=0.1),
        fake_status(mode="dead_reckoning", accepted=10, last_fix_age_s=1.4),
        fake_status(mode="fused", accepted=11, last_fix_age_s=0.1),
        fake_status(mode="lost", accepted=11, rejected=10, last_fix_age_s=2.1),
        fake_status(mode="fused", accepted=14, rejected=10, reacquired=1, last_fix_age_s=0.1),
    ]
    lines = []
    for t, s in enumerate(stream):
        rep.report(s, 100.0 + t)
        lines.extend(_messages(caplog))
    mode_lines = [(lvl, m) for lvl, m in lines if "->" in m]
    assert [m.split(" (")[1].split(")")[0] for _, m in mode_lines] == [
        "dead_reckoning -> fused", "fused -> dead_reckoning", "dead_reckoning -> fused", "fused -> lost",
        "lost -> fused"]
    assert "first pose from agreeing fixes" in mode_lines[0][1] and "first" not in mode_lines[2][1]
    assert [lvl for lvl, _ in mode_lines] == [logging.INFO, logging.WARNING, logging.INFO, logging.WARNING,
                                              logging.INFO]
    assert "last accepted fix 1.4 s old" in mode_lines[1][1]
    assert "re-acquired" in mode_lines[4][1]
    # the re-acquisition is said once (by the mode line), the 10 gate rejections once
    assert sum("re-acquisition" in m for _, m in lines) == 0
    assert [m for _, m in lines if "rejected by the chi-square gate" in m] == [
        "localization: 10 fix(es) rejected by the chi-square gate (outliers, or the pose is off) (10 since start)"]


@pytest.mark.parametrize("counter", sorted(COUNTER_LINES))
def test_a_counter_that_keeps_rising_is_logged_at_most_once_per_interval_with_the_sum(
        counter: str, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.DEBUG, logger="wmr_drive")
    rep = LocalizationReporter(min_interval_s=10.0)
    fused = {"mode": "fused", "accepted": 1}
    rep.report(fake_status(**fused), 0.0)
    _messages(caplog)
    lines: list[tuple[float, int, str]] = []
    for k in range(1, 31):  # the counter rises by one every second for 30 s
        rep.report(fake_status(**fused, **{counter: k}), float(k))
        lines.extend((float(k), lvl, m) for lvl, m in _messages(caplog))
    assert [(t, m.split(" ")[1]) for t, _, m in lines] == [(1.0, "1"), (11.0, "10"), (21.0, "10")]
    assert all(lvl == COUNTER_LINES[counter].level for _, lvl, _ in lines)
    assert lines[-1][2].endswith("(21 since start)")
    # the stop flushes what the interval still holds
    rep.report(fake_status(**fused, **{counter: 30}), 30.5, flush=True)
    assert [m.split(" ")[1] for _, m in _messages(caplog)] == ["9"]
    rep.report(fake_status(**fused, **{counter: 30}), 31.0, flush=True)
    assert _messages(caplog) == []


def test_clamps_and_too_old_fixes_are_warnings_naming_the_keys(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.DEBUG, logger="wmr_drive")
    rep = LocalizationReporter()
    rep.report(fake_status(clamped=2, too_old=3), 0.0)
    lines = dict((m.split(" ")[2], (lvl, m)) for lvl, m in _messages(caplog))
    assert lines["parameter"][0] == logging.WARNING and "localization.multiplier_bounds" in lines["parameter"][1]
    assert lines["fix(es)"][0] == logging.WARNING and "localization.history_s" in lines["fix(es)"][1]


def test_a_lockstep_run_whose_fixes_stop_logs_fused_then_dead_reckoning_and_nothing_per_cycle(
        caplog: pytest.LogCaptureFixture) -> None:
    cfg = load(REPO / "config" / "sim.yaml", [
        "localization.enabled=true",
        "sim.pose_fixes={rate_hz: 5, sigma_xy_m: 0.01, latency_s: 0.1, stop_s: 4}", "sim.seed=3"])
    rep = LocalizationReporter(min_interval_s=10.0)
    caplog.set_level(logging.DEBUG, logger="wmr_drive")

    def every_second(t_s: float, core: Any, robot: Any) -> None:  # what supervise() does in `run`
        if round(t_s * 100) % 100 == 0:
            rep.report(core.localization_status(), t_s)

    simulate(cfg, {"kind": "line", "start": [0, 0], "end": [3, 0], "speed": 0.2}, 8.0, on_cycle=every_second)
    lines = _messages(caplog)
    modes = [m.split(" (")[1].split(")")[0] for _, m in lines if "->" in m]
    assert modes == ["dead_reckoning -> fused", "fused -> dead_reckoning"]
    assert len(lines) <= 3  # 800 cycles, two or three lines
