"""`wmr-drive bench`: a short smoke run of the whole bench, and its bookkeeping on hand-made numbers.

No assertion here is about speed: the machine is shared and noisy. The smoke run only checks that
every section is there and holds finite numbers, and that simulate ran the whole diagonal.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from wmr_drive.tools.bench.probes import PhasedLoopStats
from wmr_drive.tools.bench.report import evaluate_targets, median_results, render_table

REPO = Path(__file__).resolve().parents[2]
SECTIONS = ("loop", "cpu", "telemetry", "simulate", "startup")
pytestmark = pytest.mark.clock_free  # judges no timing (generous floors only): beside lock-step tests is fine


def _finite_numbers(section: dict[str, Any]) -> dict[str, float]:
    return {k: v for k, v in section.items() if isinstance(v, int | float) and not isinstance(v, bool)}


def test_phase_statistics_cover_only_the_cycles_recorded_after_the_mark() -> None:
    stats = PhasedLoopStats(rate_hz=100.0)
    for lateness_ms in (1.0, 2.0, 3.0):
        stats.record(lateness_ms * 1e-3, 1e-4, 0.01)
    stats.count_overrun()
    stats.mark()
    stats.record(10e-3, 2e-4, 0.01)
    stats.record(20e-3, 4e-4, 0.012)
    stats.count_overrun()
    s = stats.phase_summary()
    assert s["cycles"] == 2  # the two after the mark
    assert s["overruns"] == 1  # 2 in total, 1 of them before the mark
    assert s["lateness_p50_us"] == pytest.approx(15_000.0)  # median of 10 and 20 ms
    assert s["lateness_max_us"] == pytest.approx(20_000.0)
    assert s["cycle_max_us"] == pytest.approx(400.0)
    assert s["period_p50_ms"] == pytest.approx(11.0)  # median of 10 and 12 ms


def test_phase_statistics_read_the_ring_in_time_order_after_it_wraps() -> None:
    stats = PhasedLoopStats(rate_hz=100.0, window=4)
    for k in (1, 2, 3):
        stats.record(k * 1e-3, 0.0, 0.01)
    stats.mark()
    for k in (4, 5, 6):  # the ring of 4 now holds 5, 6, 3, 4 (next write at index 2)
        stats.record(k * 1e-3, 0.0, 0.01)
    s = stats.phase_summary()
    assert s["cycles"] == 3  # 4, 5, 6
    assert s["lateness_p50_us"] == pytest.approx(5_000.0)  # median of 4, 5, 6 ms
    assert s["lateness_max_us"] == pytest.approx(6_000.0)


def _fake_results(cpu_pp: float, cycle_p50_us: float) -> dict[str, Any]:
    return {
        "machine": {"cpu_model": "test", "cores": 2, "python": "3.11", "implementation": "CPython",
                    "kernel": "x", "date": "today", "load_avg_1m_at_start": 0.0},
        "seconds": 1.0,
        "loop": {"cycle_p50_us": cycle_p50_us, "lateness_p99_minus_baseline_us": 200.0},
        "cpu": {"daemon_minus_baseline_pp": cpu_pp},
        "telemetry": {"pose_age_p50_us": 2000.0},
        "simulate": {"process_real_time_factor": 250.0},
        "startup": {"start_to_ready_s": 1.0},
    }


def test_a_value_equal_to_its_target_meets_it_and_a_worse_one_does_not() -> None:
    verdicts = {t["key"]: t["met"] for t in evaluate_targets(_fake_results(cpu_pp=1.5, cycle_p50_us=151.0))}
    assert verdicts["daemon_minus_baseline_pp"] is True  # 1.5 <= 1.5
    assert verdicts["cycle_p50_us"] is False  # 151 > 150
    assert verdicts["lateness_p99_minus_baseline_us"] is True  # 200 <= 200
    assert verdicts["process_real_time_factor"] is True  # 250 >= 250
    assert verdicts["pose_age_p50_us"] is False  # 2000 > 1000


def test_repeats_are_reduced_to_per_number_medians() -> None:
    repeats = [_fake_results(2.0, 100.0), _fake_results(9.0, 500.0), _fake_results(4.0, 140.0)]
    merged = median_results(repeats)
    assert merged["cpu"]["daemon_minus_baseline_pp"] == 4.0  # median of 2, 9, 4
    assert merged["loop"]["cycle_p50_us"] == 140.0  # median of 100, 500, 140
    assert merged["cpu"]["per_repeat"]["daemon_minus_baseline_pp"] == [2.0, 9.0, 4.0]
    assert {t["key"]: t["met"] for t in merged["targets"]}["cycle_p50_us"] is True  # 140 <= 150


def test_bench_json_has_every_section_with_finite_numbers() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "wmr_drive.cli", "bench", "--seconds", "2", "--json"],
        capture_output=True, text=True, cwd=REPO, timeout=180,
    )
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-4000:]
    results = json.loads(done.stdout)
    for name in SECTIONS:
        numbers = _finite_numbers(results[name])
        assert numbers, f"section {name} has no numbers"
        bad = {k: v for k, v in numbers.items() if not math.isfinite(v)}
        assert not bad, f"section {name}: non-finite {bad}"
    assert results["machine"]["cores"] >= 1 and results["machine"]["python"].startswith("3.")
    # floor(1000 s / 0.01 s) + 1 = 100001 cycles from t = 0: 1000.01 s of robot time.
    assert results["simulate"]["robot_time_s"] == pytest.approx(1000.01, abs=0.011)
    # 2 s at 100 Hz is 200 cycles; a generous floor only proves the loop ran through the phase.
    assert results["loop"]["cycles"] >= 50
    assert results["telemetry"]["pose_samples"] >= 10  # 2 s at 50 Hz is 100 samples
    assert results["startup"]["samples"] == 3  # one start -> READY per real-time run
    assert [t["key"] for t in results["targets"]] == [
        "daemon_minus_baseline_pp", "cycle_p50_us", "lateness_p99_minus_baseline_us",
        "pose_age_p50_us", "process_real_time_factor", "start_to_ready_s",
    ]
    # The cycle split (the no-subscriber run) covers that run's cycles, and every part took time.
    loop = results["loop"]
    assert loop["phase_cycles"] >= 50 and loop["phases_run_cycle_p50_us"] > 0.0
    assert all(loop[f"{name}_p50_us"] > 0.0 for name in ("read", "update", "write", "publish"))
    assert loop["python_can_p50_us"] > 0.0 and 0.0 < loop["python_can_share_pct"] < 100.0
    assert all(isinstance(t["met"], bool) for t in results["targets"])
    assert "[targets]" in render_table(results)
