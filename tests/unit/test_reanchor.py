"""Re-anchoring the reference along its path (core/reanchor.py): the trajectory time whose reference
is level with a pose, found by Newton steps along the path; unchanged where the reference is at rest."""

from __future__ import annotations

import math

import pytest

from wmr_drive.core.reanchor import along_track_m, reanchored_time_s
from wmr_drive.core.trajectories import circle, hold_at, line

DIAGONAL = line((0.0, 0.0), (10.0, 10.0), 0.1, theta0_rad=math.pi / 4)


@pytest.mark.parametrize("ahead_m", [0.5, -0.3, 0.0])
def test_on_a_line_the_reference_moves_to_the_pose_s_projection(ahead_m: float) -> None:
    t_s = 60.0
    ref = DIAGONAL.sample(t_s)
    u = (math.sqrt(0.5), math.sqrt(0.5))
    # The pose: ahead_m along the line and 0.2 m across it.
    x, y = ref.x_m + ahead_m * u[0] - 0.2 * u[1], ref.y_m + ahead_m * u[1] + 0.2 * u[0]
    t_new = reanchored_time_s(DIAGONAL, t_s, x, y)
    assert t_new == pytest.approx(t_s + ahead_m / 0.1, abs=1e-3)
    residual, ux, uy = along_track_m(DIAGONAL, t_new, x, y)
    assert abs(residual) < 1e-4 and (ux, uy) == pytest.approx(u)


def test_on_a_circle_it_converges_along_the_arc() -> None:
    arc = circle((0.0, 1.0), 1.0, 0.2, turns=1.0)
    t_s = 10.0
    ref = arc.sample(t_s + 2.0)  # the pose is where the reference will be 2 s later, 5 cm outside the circle
    x, y = ref.x_m * 1.05, 1.0 + (ref.y_m - 1.0) * 1.05
    t_new = reanchored_time_s(arc, t_s, x, y)
    assert t_new == pytest.approx(t_s + 2.0, abs=0.01)
    assert abs(along_track_m(arc, t_new, x, y)[0]) < 1e-4


def test_it_stays_within_the_trajectory_and_leaves_a_resting_reference_alone() -> None:
    end_s = DIAGONAL.duration_s
    far = reanchored_time_s(DIAGONAL, end_s - 20.0, 50.0, 50.0)  # far beyond the end
    assert end_s - 20.0 < far < end_s
    assert reanchored_time_s(DIAGONAL, 0.0, 1.0, 1.0) == 0.0  # at rest at the start: v = 0
    assert reanchored_time_s(DIAGONAL, end_s + 1.0, 1.0, 1.0) == end_s + 1.0  # ended
    held = hold_at((1.0, 2.0, 0.0))
    assert reanchored_time_s(held, 0.5, 3.0, 2.0) == 0.5
