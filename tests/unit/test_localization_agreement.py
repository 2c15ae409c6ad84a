"""The first pose from agreeing fixes (core/localization/agreement.py and the estimator's start-up).

A misdetected first fix (a tag read 0.5 m off) must not start the filter away from the robot: the
first pose comes from initial_fixes fixes that agree with each other and with the wheels' motion.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest

from tests.unit.synthetic_drive import Drive, params, run
from wmr_drive.core.localization import Estimator, PoseFix
from wmr_drive.core.localization.agreement import Candidate, agreed_pose


def _cand(t_s: float, fix_xy: tuple[float, float], odo: tuple[float, float, float],
          theta_rad: float | None = None) -> Candidate:
    return Candidate(t_s, fix_xy[0], fix_xy[1], theta_rad, 0.01, None if theta_rad is None else 0.02, odo)


def test_fixes_of_a_robot_at_rest_agree_within_their_noise_and_give_their_mean() -> None:
    cands = [_cand(0.2 * k, (1.0 + dx, 2.0 + dy), (0.0, 0.0, 0.0)) for k, (dx, dy) in
             enumerate([(0.01, 0.0), (-0.01, 0.005), (0.0, -0.005)])]
    pose = agreed_pose(cands, 3.0, 0.15)
    assert pose is not None and pose[2] is None
    assert pose[:2] == pytest.approx((1.0, 2.0), abs=1e-12)


def test_one_fix_half_a_metre_off_breaks_the_agreement() -> None:
    cands = [_cand(0.0, (1.5, 2.0), (0.0, 0.0, 0.0)), _cand(0.2, (1.0, 2.0), (0.0, 0.0, 0.0)),
             _cand(0.4, (1.0, 2.0), (0.0, 0.0, 0.0))]
    assert agreed_pose(cands, 3.0, 0.15) is None


def test_a_moving_robot_agrees_with_its_wheels_even_in_a_rotated_frame_and_is_placed_at_the_newest() -> None:
    # The wheels roll 0.2 m per fix along +x; the fixes see the same track along +y (frame rotated 90 deg).
    cands = [_cand(0.2 * k, (5.0, 0.2 * k), (0.2 * k, 0.0, 0.0)) for k in range(3)]
    pose = agreed_pose(cands, 3.0, 0.0)
    assert pose is not None
    # Placed with the filter's own heading (the rotation is only tolerated, not known): the mean
    # of each fix moved by the wheels' motion since it.
    assert pose[:2] == pytest.approx((5.0 + 0.2, 0.2), abs=1e-12)
    same = [_cand(0.2 * k, (1.0 + 0.2 * k, 2.0), (0.2 * k, 0.0, 0.0)) for k in range(3)]
    assert agreed_pose(same, 3.0, 0.0) == pytest.approx((1.4, 2.0, None))


def test_fixes_that_stand_still_while_the_wheels_roll_do_not_agree() -> None:
    cands = [_cand(0.2 * k, (1.0, 2.0), (0.3 * k, 0.0, 0.0)) for k in range(3)]
    assert agreed_pose(cands, 3.0, 0.0) is None
    # ... unless the wheels' own doubt covers it (a huge prior sigma of the radius multipliers).
    assert agreed_pose(cands, 3.0, 2.0) is not None


def test_headings_must_agree_too_and_give_the_mean_offset() -> None:
    good = [_cand(0.2 * k, (1.0, 2.0), (0.0, 0.0, 0.1), theta_rad=0.6 + 0.01 * (k - 1)) for k in range(3)]
    pose = agreed_pose(good, 3.0, 0.15)
    assert pose is not None and pose[2] == pytest.approx(0.6, abs=1e-9)
    bad = [*good[:2], _cand(0.4, (1.0, 2.0), (0.0, 0.0, 0.1), theta_rad=1.6)]
    assert agreed_pose(bad, 3.0, 0.15) is None


def _offset_first(count: int) -> Callable[[Drive], PoseFix]:
    seen = [0]

    def make(drive: Drive) -> PoseFix:
        seen[0] += 1
        return drive.fix(offset_m=(0.5, 0.0) if seen[0] <= count else (0.0, 0.0))
    return make


@pytest.mark.parametrize("count", [1, 2])
def test_a_misdetected_first_fix_does_not_start_the_filter_and_the_next_agreeing_ones_do(count: int) -> None:
    est, drive = Estimator(params(), (0.0, 0.0, 0.0)), Drive(seed=21)
    outcomes = run(est, drive, 3.0, fix=_offset_first(count))
    first = outcomes.index("initialized")
    assert first == count + 2 and set(outcomes[:first]) == {"acquiring"}
    assert est.counters["rejected"] == 0 and not est.lost
    assert math.hypot(est.x[0] - drive.x_m, est.x[1] - drive.y_m) < 0.03  # on the robot, not 0.5 m off


def test_with_initial_fixes_1_the_first_fix_starts_the_filter_unchecked_as_before() -> None:
    est, drive = Estimator(params(initial_fixes=1), (0.0, 0.0, 0.0)), Drive(seed=21)
    outcomes = run(est, drive, 3.0, fix=_offset_first(1))
    assert outcomes[0] == "initialized"
    assert est.counters["rejected"] > 0  # the filter started 0.5 m off and rejects the true fixes


def test_acquiring_is_reported_until_the_first_pose_and_set_pose_starts_over() -> None:
    est, drive = Estimator(params(), (0.0, 0.0, 0.0)), Drive(seed=22)
    assert not est.acquiring
    outcomes = run(est, drive, 0.35)
    assert outcomes == ["acquiring"] and est.acquiring and est.mode(drive.t_s) == "dead_reckoning"
    run(est, drive, 0.6)
    assert est.initialized and not est.acquiring
    est.set_pose(0.0, 0.0, 0.0)
    assert not est.acquiring and not est.initialized
