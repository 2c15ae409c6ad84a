"""The loop's timing statistics (wmr_drive.runtime.loop_stats): numpy's percentiles without numpy."""

from __future__ import annotations

import random

import numpy as np
import pytest

from wmr_drive.runtime.loop_stats import LoopStats, percentile


@pytest.mark.parametrize("n", [1, 2, 3, 10, 777, 2048])
def test_percentiles_equal_numpys_default_linear_interpolation(n: int) -> None:
    rng = random.Random(n)
    values = sorted(rng.expovariate(1e4) for _ in range(n))
    for q in (0.0, 1.0, 37.5, 50.0, 99.0, 100.0):
        assert percentile(values, q) == pytest.approx(float(np.percentile(values, q)), rel=1e-12, abs=0.0)


def test_the_summary_covers_the_last_window_of_cycles_and_skips_the_first_period() -> None:
    stats = LoopStats(rate_hz=100.0, window=16)
    for k in range(40):  # the ring then holds cycles 24..39
        stats.record(lateness_s=k * 1e-4, compute_s=k * 1e-5, period_s=0.0 if k == 0 else 0.01)
    stats.count_overrun()
    s = stats.summary()
    recent = list(range(24, 40))
    assert s["cycles"] == 40 and s["overruns"] == 1
    assert s["lateness_p50_us"] == pytest.approx(float(np.percentile(recent, 50)) * 100.0)
    assert s["lateness_p99_us"] == pytest.approx(float(np.percentile(recent, 99)) * 100.0)
    assert s["lateness_max_us"] == pytest.approx(3900.0) and s["lateness_max_since_start_us"] == pytest.approx(3900.0)
    assert s["cycle_p99_us"] == pytest.approx(float(np.percentile(recent, 99)) * 10.0)
    assert s["period_p50_ms"] == pytest.approx(10.0)


def test_before_the_window_fills_only_recorded_cycles_count() -> None:
    stats = LoopStats(rate_hz=100.0, window=16)
    assert stats.summary()["lateness_p99_us"] == 0.0
    stats.record(2e-3, 1e-4, 0.0)  # the first cycle has no period yet
    s = stats.summary()
    assert s["lateness_p50_us"] == pytest.approx(2000.0) and s["period_p50_ms"] == 0.0
