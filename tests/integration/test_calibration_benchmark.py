"""Issue 14's acceptance figures, judged on ground truth (wmr_drive/tools/bench/calibration_scenarios.py).

`make test` runs every scenario that has a check over 3 seeds; `pytest -m calibration_long` runs
the benchmark's 20 seeds (what `wmr-drive bench --calibration` reports; about half an hour on
this machine). The clean worn-wheel case, the reference of the "within 2x the clean case"
checks, runs once per seed set. Each failure names its figure and its limit. The estimator's
cost (a timing) is the bench's to report, not a test's.
"""

from __future__ import annotations

from typing import Any

import pytest

from wmr_drive.tools.bench.calibration import run_scenario, summarise
from wmr_drive.tools.bench.calibration_scenarios import SCENARIOS, scenario

CHECKED = [s.name for s in SCENARIOS if s.checks]
_RUNS: dict[tuple[str, tuple[int, ...]], list[dict[str, float]]] = {}


def _result(name: str, seeds: tuple[int, ...]) -> dict[str, Any]:
    s = scenario(name)
    names = {name} | {c.relative_to for c in s.checks if c.relative_to is not None}
    result: dict[str, Any] = summarise({n: _result_runs(n, seeds) for n in names})[name]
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


@pytest.mark.timeout(900)
def test_the_calibrated_robot_tracks_about_as_well_as_one_that_knows_its_geometry() -> None:
    # The 5 mm cross-track bar sits at the noise floor (docs/calibration.md, "What sets the floor"):
    # what calibration must deliver is the floor, i.e. the filter told the true geometry.
    seeds = (1, 2, 3)
    learnt = [r["cross_rms_m"] for r in _result_runs("worn-R", seeds)]
    known = [r["cross_rms_m"] for r in _result_runs("worn-R-known", seeds)]
    ratio = sum(v * v for v in learnt) ** 0.5 / sum(v * v for v in known) ** 0.5
    assert ratio <= 1.25, f"cross-track RMS {ratio:.2f}x the known-geometry floor (limit 1.25x)"
    assert max(known) < 0.006  # the floor itself: millimetres, not the centimetres of a broken fusion


def _result_runs(name: str, seeds: tuple[int, ...]) -> list[dict[str, float]]:
    if (name, seeds) not in _RUNS:
        _RUNS[(name, seeds)] = run_scenario(scenario(name), seeds)
    return _RUNS[(name, seeds)]
