"""The estimator's rules hold at any fix rate: motion capture at 100 Hz teaches as 5 Hz tags do."""

from __future__ import annotations

import pytest

from tests.unit.synthetic_drive import LA_M, WORN_RIGHT, Drive, figure8, params, run
from wmr_drive.core.localization import Estimator
from wmr_drive.core.localization.ekf import CR, LA
from wmr_drive.core.localization.params import chi2_quantile


@pytest.mark.parametrize("fix_every", [20, 1])  # 5 Hz and 100 Hz
def test_the_parked_freeze_does_not_depend_on_the_fix_rate(fix_every: int) -> None:
    # 100 Hz at 0.1 m/s is 1 mm between fixes: "parked" by a since-the-previous-fix rule.
    est, drive = Estimator(params(), (0.0, 0.0, 0.0)), Drive(seed=4)
    run(est, drive, 40.0, fix_every=fix_every)
    assert abs(est.x[CR] / WORN_RIGHT - 1.0) < 0.005
    assert est.sigma(CR) < 0.005


def test_parked_means_no_parameter_update_at_100_hz_too() -> None:
    est, drive = Estimator(params(), (0.0, 0.0, 0.0)), Drive(seed=4)
    run(est, drive, 5.0, fix_every=1, motion=lambda t: (0.0, 0.0))
    assert est.x[CR] == 1.0 and est.counters["accepted"] > 400


def test_the_guard_fires_as_rarely_per_second_at_100_hz_as_at_5_hz() -> None:
    p = params()
    assert p.guard_threshold(2) == pytest.approx(chi2_quantile(p.guard_probability, 2))
    assert p.guard_threshold(2, 0.01) == pytest.approx(chi2_quantile(1.0 - (1.0 - p.guard_probability) / 20, 2))
    assert p.guard_threshold(3, 1.0) == p.guard_threshold(3, 0.2)  # never looser than the reference


def test_track_width_is_learnt_on_a_figure_8_at_100_hz() -> None:
    # With a per-fix guard, 100 Hz fixes raise about one false alarm a second, each freezing the
    # parameters for 3 s: l_a, learnt only in the turns after the first 20 s, would hardly move.
    est, drive = Estimator(params(), (0.0, 0.0, 0.0)), Drive(c_r=1.0, la_m=LA_M * 1.03, seed=5)
    run(est, drive, 2 * 62.83 + 5.0, figure8, fix_every=1)
    assert abs(est.x[LA] / (LA_M * 1.03) - 1.0) < 0.01
    assert est.counters["guard_holds"] < 20
