"""Re-anchoring the reference along its path (core/reanchor.py): the trajectory time whose reference
is level with a pose, found by Newton steps along the path; unchanged where the reference is at rest.
And the resumed reference's ramp from rest (state_machine_localization.ramp_reference)."""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import pytest

from wmr_drive.core.reanchor import Resume, along_track_m, reanchored_time_s
from wmr_drive.core.state_machine_localization import ramp_reference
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


def _ramping(ramp_s: float = 0.2) -> tuple[Any, Any]:
    machine = SimpleNamespace(trajectory=DIAGONAL, stopping=False, lost_since_s=None, trajectory_t0_s=0.0)
    loc = SimpleNamespace(resume_ramp=Resume(DIAGONAL, 10.0, ramp_s))
    return machine, loc


def test_the_resumed_reference_ramps_from_rest_at_the_acceleration_of_the_ramp() -> None:
    machine, loc = _ramping()
    ref = DIAGONAL.sample(50.0)
    ramp_reference(machine, loc, ref, 10.05, 0.01)  # a quarter into the ramp
    assert ref.v_m_s == pytest.approx(0.025) and ref.a_m_s2 == pytest.approx(0.1 / 0.2)
    assert machine.trajectory_t0_s == pytest.approx(0.75 * 0.01)  # the clock advanced k dt, not dt
    ramp_reference(machine, loc, DIAGONAL.sample(50.0), 10.21, 0.01)
    assert loc.resume_ramp is None  # done: full rate


@pytest.mark.parametrize("change", ["stopping", "lost", "other"])
def test_a_stop_a_new_loss_or_another_trajectory_ends_the_ramp(change: str) -> None:
    machine, loc = _ramping()
    if change == "stopping":
        machine.stopping = True
    elif change == "lost":
        machine.lost_since_s = 10.02
    else:
        machine.trajectory = hold_at((0.0, 0.0, 0.0))
    ref = DIAGONAL.sample(50.0)
    ramp_reference(machine, loc, ref, 10.05, 0.01)
    assert loc.resume_ramp is None and ref.v_m_s == pytest.approx(0.1) and machine.trajectory_t0_s == 0.0
