"""The state machine with localization (pure): odometry until the first fix, then the fused pose; the
estimated geometry reaches the kinematics rate-limited; `lost` holds the trajectory and resumes it.

A small closed loop without the simulator: the wheels follow the commands at once, the true robot
has a worn right wheel (C_r = 0.818), fixes are its true pose.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import random
from typing import Any

import pytest

from drivers.base import DriveStatus, WheelFeedback
from tests.unit.synthetic_drive import LA_M, R_M, WORN_RIGHT
from tests.unit.synthetic_drive import params as loc_params
from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.core.localization import PoseFix
from wmr_drive.core.samples import CycleSample
from wmr_drive.core.state_machine import CoreParams, CycleInputs, QueuedCommand, SetPose, StartTrajectory, State, Stop
from wmr_drive.core.state_machine import StateMachine as Machine
from wmr_drive.runtime.trajectory_specs import parse_trajectory

GEOMETRY = DiffDriveGeometry(wheel_radius_m=R_M, track_half_width_m=LA_M)
DIAGONAL = {"kind": "line", "start": [0, 0], "end": [10, 10], "speed": 0.1}


def core_params(localization: bool, controller: str = "kanayama", **loc: Any) -> CoreParams:
    return CoreParams(
        rate_hz=100.0, controller=controller, gains={}, feedforward=controller == "proposed",
        compensator="reference",
        wheel_speed_limit_rad_s=20.0, wheel_accel_limit_rad_s2=100.0, linear_speed_limit_m_s=1.5,
        angular_speed_limit_rad_s=6.0, feedback_timeout_s=0.05, heartbeat_timeout_s=0.3,
        cmd_vel_timeout_s=0.5, arm_timeout_s=1.0, localization=loc_params(**loc) if localization else None,
    )


class Loop:
    """One machine, wheels that follow its commands, and the true pose of a robot with a worn right wheel."""

    def __init__(self, localization: bool = True, seed: int = 0, controller: str = "kanayama", **loc: Any) -> None:
        self.machine = Machine(core_params(localization, controller, **loc), GEOMETRY)
        self.t_s = 0.0
        self.angles = [0.0, 0.0]
        self.speeds = [0.0, 0.0]
        self.truth = [0.0, 0.0, 0.0]
        self.rng = random.Random(seed)
        self.samples: list[CycleSample] = []
        self.started = False

    def step(self, *commands: Any, fixes: tuple[PoseFix, ...] = ()) -> CycleSample:
        status = DriveStatus(armed=True, state="CLOSED_LOOP", error_code=0, error_text="", alive_stamp_s=self.t_s)
        inputs = CycleInputs(self.t_s, None if not self.samples else 0.01,
                             WheelFeedback(self.angles[0], self.speeds[0], self.t_s),
                             WheelFeedback(self.angles[1], self.speeds[1], self.t_s), status, status, fixes=fixes)
        out = self.machine.step(inputs, [QueuedCommand(i + 1, c) for i, c in enumerate(commands)])
        if out.wheel_speeds_rad_s is not None:
            self.speeds = list(out.wheel_speeds_rad_s)
        rim_r, rim_l = WORN_RIGHT * R_M * self.speeds[0] * 0.01, R_M * self.speeds[1] * 0.01
        s, a = 0.5 * (rim_r + rim_l), (rim_r - rim_l) / (2 * LA_M)
        x, y, th = self.truth
        self.truth = [x + s * math.cos(th + a / 2), y + s * math.sin(th + a / 2), th + a]
        self.angles = [self.angles[0] + self.speeds[0] * 0.01, self.angles[1] + self.speeds[1] * 0.01]
        self.samples.append(out.sample)
        self.t_s = round(self.t_s + 0.01, 9)
        return out.sample

    def fix(self, offset_m: float = 0.0) -> PoseFix:
        x, y, _ = self.truth
        return PoseFix(x + offset_m + self.rng.gauss(0, 0.01), y + self.rng.gauss(0, 0.01), None, self.t_s, 0.01, None)

    def track(self, duration_s: float, *, fixes: bool = True, offset_m: float = 0.0) -> None:
        if not self.started:
            self.step()
            self.step()
            assert self.machine.state == State.IDLE
            self.step(StartTrajectory(parse_trajectory(DIAGONAL)))
            self.started = True
        for k in range(round(duration_s / 0.01)):
            self.step(fixes=(self.fix(offset_m),) if fixes and k % 20 == 19 else ())

    def true_cross_track_m(self) -> float:
        return (self.truth[1] - self.truth[0]) / math.sqrt(2.0)


def test_without_fixes_the_machine_does_exactly_what_it_does_without_localization() -> None:
    plain, loc = Loop(localization=False, controller="proposed"), Loop(localization=True, controller="proposed")
    plain.track(8.0, fixes=False)
    loc.track(8.0, fixes=False)
    for a, b in zip(plain.samples, loc.samples, strict=True):
        assert (b.x_m, b.y_m, b.theta_rad, b.right_cmd_rad_s, b.left_cmd_rad_s, b.cross_track_m) == \
               (a.x_m, a.y_m, a.theta_rad, a.right_cmd_rad_s, a.left_cmd_rad_s, a.cross_track_m)
        assert a.pose_source is None and b.pose_source == "odometry"
        assert (b.odom_x_m, b.odom_y_m) == (a.x_m, a.y_m)
    assert loc.samples[-1].localization is not None and loc.samples[-1].localization.mode == "dead_reckoning"


@pytest.mark.parametrize("controller", ["kanayama", "proposed"])
def test_fixes_take_over_without_a_jump_and_bring_the_true_robot_onto_the_line(controller: str) -> None:
    # The proposed controller integrates wheel travel: it holds the fused heading only because the
    # wheel angles it sees follow that heading (state_machine_localization.controller_wheel_angles).
    loop = Loop(seed=1, controller=controller)
    loop.track(4.0, fixes=False)
    assert abs(loop.true_cross_track_m()) > 0.005  # odometry alone drifts (worn wheel)
    loop.track(40.0)
    sources = [s.pose_source for s in loop.samples]
    first = sources.index("fused")
    before, after = loop.samples[first - 1], loop.samples[first]
    assert math.hypot(after.x_m - before.x_m, after.y_m - before.y_m) < 0.5 * 0.01 + 0.002  # <= max correction
    assert abs(loop.true_cross_track_m()) < 0.01
    status = loop.samples[-1].localization
    assert status is not None and status.mode == "fused"
    assert abs(status.right_radius_multiplier / WORN_RIGHT - 1.0) < 0.01
    odo_err = math.hypot(loop.samples[-1].odom_x_m - loop.truth[0], loop.samples[-1].odom_y_m - loop.truth[1])
    assert odo_err > 0.05  # the raw odometry is still the uncalibrated one


def test_the_estimated_geometry_reaches_the_kinematics_only_converged_and_rate_limited() -> None:
    loop = Loop(seed=2, apply_max_step_per_s=0.01)
    applied: list[float] = []
    for _ in range(60):
        loop.track(1.0)
        applied.append(loop.machine.controller.geometry.right_radius_multiplier)
    status = loop.samples[-1].localization
    assert status is not None
    assert loop.machine.limiter.geometry is loop.machine.controller.geometry is loop.machine.geometry
    assert loop.machine.odometry.geometry == GEOMETRY  # raw odometry keeps the configured one
    steps = [abs(b - a) for a, b in itertools.pairwise(applied)]
    assert max(steps) <= 0.01 + 1e-12  # at most apply_max_step_per_s over each second
    assert applied[0] == 1.0  # not converged after 1 s: configured
    assert applied[-1] == pytest.approx(status.right_radius_multiplier, abs=0.003)


@pytest.mark.parametrize("reanchor", [False, True])
def test_lost_holds_the_trajectory_and_a_reacquisition_resumes_it(reanchor: bool) -> None:
    # no heading probe (test_localization_probe.py has it)
    loop = Loop(seed=3, probe_distance_m=0.0, reanchor=reanchor)
    loop.track(25.0)
    machine = loop.machine
    loop.track(0.2 * 10, offset_m=1.0)  # ten fixes 1 m off: rejected ten times in a row
    assert machine.localizer is not None and machine.localizer.mode == "lost"
    held_ref = (loop.samples[-1].x_ref_m, loop.samples[-1].y_ref_m)
    loop.track(0.3, fixes=False)
    assert machine.state == State.TRACKING
    assert loop.samples[-1].right_cmd_rad_s == 0.0 and loop.samples[-1].left_cmd_rad_s == 0.0
    assert (loop.samples[-1].x_ref_m, loop.samples[-1].y_ref_m) == held_ref  # the reference waits
    loop.track(0.2 * 3, offset_m=1.0)  # the robot stands: three agreeing fixes re-acquire
    assert machine.localizer.mode == "fused"
    loop.track(2.0)
    last = loop.samples[-1]
    moved_m = math.hypot(last.x_ref_m - held_ref[0], last.y_ref_m - held_ref[1])
    assert last.localization is not None and last.localization.reacquired == 1
    if not reanchor:  # it resumed where it stopped: 2 s of tracking since moved the reference 0.2 m
        assert moved_m == pytest.approx(0.2, abs=0.011) and last.localization.reanchors == 0
        return
    # Re-anchored: the fixes put the robot 1 m further along x, 0.707 m of it along the diagonal,
    # which the reference took at once (the robot never drives it); then it resumed from rest,
    # its clock ramped up at the acceleration limit: 2 s at 0.1 m/s less half the ramp's time.
    ramp_s = 0.1 / machine.motion.accel_m_s2
    assert last.localization.reanchors == 1 and last.localization.reanchor_m == pytest.approx(math.sqrt(0.5), abs=0.03)
    assert moved_m == pytest.approx(last.localization.reanchor_m + 0.1 * (2.0 - 0.5 * ramp_s), abs=0.011)
    speeds = [0.5 * R_M * (s.right_cmd_rad_s * WORN_RIGHT + s.left_cmd_rad_s) for s in loop.samples[-200:]]
    assert min(speeds) >= 0.0 and max(speeds) <= 0.1 + 0.05  # no surge after the jump, never backwards


def test_set_pose_puts_the_controller_back_on_odometry() -> None:
    loop = Loop(seed=4)
    loop.track(3.0)
    assert loop.samples[-1].pose_source == "fused"
    loop.step(Stop())
    for _ in range(100):
        loop.step()
    sample = loop.step(SetPose(1.0, 2.0, 0.5))
    assert sample.pose_source == "odometry" and (sample.x_m, sample.y_m, sample.theta_rad) == (1.0, 2.0, 0.5)


def test_localization_params_reject_nonsense() -> None:
    with pytest.raises(ValueError, match="history_s"):
        loc_params(history_s=0.0)
    with pytest.raises(ValueError, match="guard_probability"):
        loc_params(guard_probability=0.9999)
    assert dataclasses.replace(loc_params(), lost_after_rejects=3).lost_after_rejects == 3
