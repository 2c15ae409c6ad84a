"""The repaired proposed controller (issue 16) through the pure core and the simulated plant.

Default gains (the paper's Kp = 4, Ko = 3, K1..K4 = 1 plus Kn = 0.4), feed-forward on, the
reference compensator, speed-profiled references at 0.5 m/s^2, dt = 0.01 s. "Steady" = the last
20 % of the motion window (until the reference is at rest), ramps included: a profiled stop
must not spike. Ground truth leads the trapezoidal odometry (eq. 14) by v dt / 2 = 0.5 mm at
0.1 m/s, which is inside the bounds below and why they are judged at the paper's speed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_bus.plant import WheelParams
from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.core.limits import Limiter
from wmr_drive.core.trajectories import MotionLimits

try:  # tests/unit is not a package today; keep working if it becomes one
    from closed_loop import PAPER_LINE, TRACK_HALF_WIDTH_M, RunResult, run
except ImportError:  # pragma: no cover
    from tests.unit.closed_loop import PAPER_LINE, TRACK_HALF_WIDTH_M, RunResult, run

SIM_WHEEL = WheelParams(encoder_counts_per_rev=4096, motor_time_constant_s=0.02)  # config/sim.yaml
# A reference that jumps to its speed within one cycle: the velocity step before issue 16.
STEP = MotionLimits(accel_m_s2=1e6, angular_speed_rad_s=6.0, angular_accel_rad_s2=1e6)
SQUARE = {"kind": "waypoints", "points": [[0, 0], [2, 0], [2, 2], [0, 2], [0, 0]], "speed": 0.1}


def _steady_max(r: RunResult) -> dict[str, float]:
    """Max |error| [m] over the last 20 % of the motion window, odometry's and the truth's."""
    moving = np.flatnonzero((np.abs(r.v_ref) > 0) | (np.abs(r.omega_ref) > 0))
    end = moving[-1] + 1
    tail = slice(end - round(0.2 * end), end)
    truth_along, truth_cross = r.truth_errors()
    return {"along": float(np.abs(r.along_m[tail]).max()), "cross": float(np.abs(r.cross_m[tail]).max()),
            "truth_along": float(np.abs(truth_along[tail]).max()),
            "truth_cross": float(np.abs(truth_cross[tail]).max())}


def _converged_s(r: RunResult, threshold_m: float = 0.01) -> float:
    """Time after which the distance error stays below threshold_m [s]."""
    outside = np.flatnonzero(np.hypot(r.along_m, r.cross_m) > threshold_m)
    return 0.0 if len(outside) == 0 else float(r.t_s[outside[-1] + 1])


CASES = {
    "diagonal": PAPER_LINE,
    "circle-ccw": {"kind": "circle", "radius": 1.0, "speed": 0.1, "direction": "ccw"},
    "circle-cw": {"kind": "circle", "radius": 1.0, "speed": 0.1, "direction": "cw"},
    "square": SQUARE,
}


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize(("wheel", "bound_m"), [(None, 1e-3), (SIM_WHEEL, 2e-3)], ids=["ideal", "sim-actuators"])
def test_steady_errors_from_heading_zero_stay_within_the_bound(case: str, wheel: WheelParams | None,
                                                               bound_m: float) -> None:
    r = run("proposed", CASES[case], right_wheel=wheel, left_wheel=wheel)
    worst = _steady_max(r)
    assert max(worst.values()) < bound_m, worst
    assert _converged_s(r) < 10.0


def test_from_heading_zero_on_the_diagonal_it_converges_where_the_paper_law_does_not() -> None:
    r = run("proposed")
    assert _converged_s(r) < 10.0
    assert abs(r.cross_m[-1]) < 1e-4 and abs(r.along_m[-1]) < 1e-4
    # The paper's law from the same start: the reference compensator alone keeps a lateral
    # offset (no cross-track feedback) and lags v_r / Kp without feed-forward.
    paper = run("proposed", gains={"Kn": 0.0}, feedforward=False)
    assert abs(paper.cruise_tail(paper.cross_m).mean()) > 0.03
    assert paper.cruise_tail(paper.along_m).mean() == pytest.approx(0.1 / 4.0, rel=0.03)


def test_it_recovers_from_a_half_metre_lateral_offset() -> None:
    start = (0.5 * math.sin(math.pi / 4), -0.5 * math.cos(math.pi / 4), math.pi / 4)  # 0.5 m right of the line
    r = run("proposed", duration_s=30.0, start_pose=start)
    assert r.cross_m[0] == pytest.approx(0.5)
    assert _converged_s(r) < 12.0
    assert np.all(np.hypot(r.along_m, r.cross_m)[r.t_s >= 25.0] < 1e-3)


@pytest.mark.parametrize("speed", [0.3, 1.0, 1.5])
def test_it_stays_stable_and_converges_at_higher_speeds(speed: float) -> None:
    # spec: the cross-track rate is at most Kn, below the heading loop's pole budget, at any speed.
    trajectory = {"kind": "line", "start": [0, 0], "end": [40, 40], "speed": speed}
    start = (0.2 * math.sin(math.pi / 4), -0.2 * math.cos(math.pi / 4), math.pi / 4)  # 0.2 m off the line
    r = run("proposed", trajectory, duration_s=40.0, start_pose=start)
    distance = np.hypot(r.along_m, r.cross_m)
    assert np.all(distance[r.t_s >= 30.0] < 2e-3)
    assert np.all(np.abs(r.heading_rad) < 1.6)


def test_the_limiter_never_clips_a_profiled_start_or_stop_with_the_default_limits() -> None:
    geo = DiffDriveGeometry(0.11, TRACK_HALF_WIDTH_M)
    for trajectory in ({"kind": "line", "start": [0, 0], "end": [2, 0], "speed": 0.3},
                       {"kind": "circle", "radius": 1.0, "speed": 0.3, "turns": 0.5}, SQUARE):
        for wheel in (None, SIM_WHEEL):
            limiter = Limiter(geo, wheel_speed_rad_s=20.0, wheel_accel_rad_s2=100.0, linear_speed_m_s=1.5,
                              angular_speed_rad_s=6.0)  # config/sim.yaml
            r = run("proposed", trajectory, limiter=limiter, right_wheel=wheel, left_wheel=wheel)
            assert not r.saturated.any(), trajectory
            # Wheel accelerations stay near the profile's (0.5 m/s^2 / R = 4.5 rad/s^2), far below 100.
            assert np.abs(np.diff(r.cmd, axis=0)).max() / 0.01 < 15.0


def test_a_velocity_step_reference_makes_the_limiter_clip_the_profile_does_not() -> None:
    geo = DiffDriveGeometry(0.11, TRACK_HALF_WIDTH_M)
    circle = {"kind": "circle", "radius": 1.0, "speed": 0.3, "turns": 0.25}
    kanayama = run("kanayama", circle, limiter=Limiter(geo, 20.0, 100.0, 1.5, 6.0))
    step = run("kanayama", circle, limiter=Limiter(geo, 20.0, 100.0, 1.5, 6.0), motion=STEP)
    assert not kanayama.saturated.any()
    assert step.saturated.any()  # 0 -> 0.3 m/s in one cycle is 2.7 rad/s per 10 ms at each wheel

