"""Issue 14's acceptance figures, judged on ground truth (wmr_drive/tools/calibration_scenarios.py).

`make test` runs every scenario that has a check over 3 seeds; `pytest -m calibration_long` runs
the benchmark's 20 seeds (what `wmr-drive bench --calibration` reports; about half an hour on
this machine). The clean worn-wheel case, the reference of the "within 2x the clean case"
checks, runs once per seed set. Each failure names its figure and its limit. The estimator's
cost (a timing) is the bench's to report, not a test's.
"""

from __future__ import annotations

from typing import Any

import pytest

from wmr_drive.tools.bench_calibration import run_scenario, summarise
from wmr_drive.tools.calibration_scenarios import SCENARIOS, scenario

CHECKED = [s.name for s in SCENARIOS if s.checks]
_RUNS: dict[tuple[str, tuple[int, ...]], list[dict[str, float]]] = {}


def _result(name: str, seeds: tuple[int, ...]) -> dict[str, Any]:
    s = scenario(name)
    names = {name} | {c.relative_to for c in s.checks if c.relative_to is not None}
    for needed in names:
        if (needed, seeds) not in _RUNS:
            _RUNS[(needed, seeds)] = run_scenario(scenario(needed), seeds)
    result: dict[str, Any] = summarise({n: _RUNS[(n, seeds)] for n in names})[name]
    return result


def _assert_checks(result: dict[str, Any]) -> None:
    failed = [f"{c['text']}: {c['value']:.4g} (limit {c['limit']:g})" for c in result["checks"] if not c["passed"]]
    assert not failed, "; ".join(failed)
    assert result["checks"]


@pytest.mark.timeout(900)
@pytest.mark.parametrize("name", CHECKED)
def test_acceptance_over_three_seeds(name: str) -> None:
    _assert_checks(_result(name, (1, 2, 3)))


@pytest.mark.calibration_long
@pytest.mark.timeout(7200)
@pytest.mark.parametrize("name", CHECKED)
def test_acceptance_over_twenty_seeds(name: str) -> None:
    _assert_checks(_result(name, tuple(range(1, 21))))
