"""`estimator_cost()` (for `wmr-drive bench --calibration`): it measures the real thing (accepted fixes,
the replayed ticks) and reports medians; the numbers themselves are the bench's to judge, not a test's."""

from __future__ import annotations

import math

import pytest

from wmr_drive.tools.bench.estimator_cost import estimator_cost


def test_estimator_cost_times_predictions_and_200_ms_old_fixes_that_are_accepted() -> None:
    cost = estimator_cost(repeats=25)
    assert cost["fix_age_s"] == 0.2 and cost["replayed_ticks"] == 20
    assert cost["fixes_accepted"] >= 25 and cost["fixes_rejected"] == 0
    for key in ("predict_us_median", "predict_us_p99", "fix_ms_median", "fix_ms_p99"):
        assert math.isfinite(cost[key]) and cost[key] > 0.0
    assert cost["predict_us_p99"] >= cost["predict_us_median"]


def test_estimator_cost_refuses_a_fix_older_than_the_history() -> None:
    with pytest.raises(ValueError):
        estimator_cost(repeats=5, fix_age_s=1.5)
