"""Runs the pure core against the simulated plant in lock-step, for the §8 figure tests.

One cycle, as the daemon's loop does it: read encoders -> odometry -> reference ->
tracking errors -> controller -> (limiter) -> plant command -> plant step of dt.
Measured wheel speeds are encoder differences over the last period.
Units: m, rad, s. Results are numpy arrays, one entry per cycle (taken before the step).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim_bus.plant import Plant, WheelParams
from wmr_drive.core.controllers import make_controller
from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.core.limits import Limiter
from wmr_drive.core.odometry import Odometry
from wmr_drive.core.tracking import TrackingErrors, tracking_errors
from wmr_drive.core.trajectories import MotionLimits, Reference, Trajectory
from wmr_drive.runtime.trajectory_specs import parse_trajectory

DT_S = 0.01
NOMINAL_RADIUS_M = 0.11  # paper Table I
TRACK_HALF_WIDTH_M = 0.32  # paper Table I, l_a
PAPER_LINE: dict[str, Any] = {"kind": "line", "start": [0, 0], "end": [10, 10], "speed": 0.1}
PAPER_LINE_DURATION_S = math.hypot(10.0, 10.0) / 0.1  # 141.42 s


@dataclass
class RunResult:
    t_s: np.ndarray
    odom: np.ndarray  # (n, 3) x, y, theta as odometry sees it
    truth: np.ndarray  # (n, 3) plant ground truth
    ref: np.ndarray  # (n, 3) reference x, y, theta
    along_m: np.ndarray  # tracking errors of the odometry pose (the controller's view)
    cross_m: np.ndarray
    heading_rad: np.ndarray
    cmd: np.ndarray  # (n, 2) right, left as sent
    v_ref: np.ndarray  # reference v_r [m/s] and omega_r [rad/s]
    omega_ref: np.ndarray
    saturated: np.ndarray  # True where the limiter changed the controller's command
    trajectory: Trajectory

    def tail(self, values: np.ndarray, fraction: float = 0.2) -> np.ndarray:
        """The last `fraction` of a run (the spec's 'steady' window)."""
        n = len(values)
        return values[n - max(1, round(n * fraction)) :]

    def cruise_tail(self, values: np.ndarray, fraction: float = 0.2) -> np.ndarray:
        """The last `fraction` of the cruise, where the reference moves at its top speed: the
        steady window of a lag figure (v_r / Kp is the lag at a constant v_r, not in the ramps)."""
        cruise = np.flatnonzero(np.abs(self.v_ref) >= np.abs(self.v_ref).max() - 1e-12)
        return self.tail(values[cruise], fraction)

    def truth_errors(self) -> tuple[np.ndarray, np.ndarray]:
        """(along, cross) errors of the ground truth against the reference [m]."""
        th = self.truth[:, 2]
        dx = self.ref[:, 0] - self.truth[:, 0]
        dy = self.ref[:, 1] - self.truth[:, 1]
        return (np.cos(th) * dx + np.sin(th) * dy, -np.sin(th) * dx + np.cos(th) * dy)

    def odom_truth_distance_m(self) -> np.ndarray:
        return np.hypot(self.odom[:, 0] - self.truth[:, 0], self.odom[:, 1] - self.truth[:, 1])


def run(
    controller: str,
    trajectory: Mapping[str, Any] = PAPER_LINE,
    *,
    duration_s: float | None = None,
    start_pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
    gains: Mapping[str, float] | None = None,
    feedforward: bool | None = None,
    compensator: str = "reference",
    right_wheel: WheelParams | None = None,
    left_wheel: WheelParams | None = None,
    right_radius_multiplier: float = 1.0,
    limiter: Limiter | None = None,
    dt_s: float = DT_S,
    motion: MotionLimits = MotionLimits(),  # noqa: B008 (frozen)
) -> RunResult:
    """Track `trajectory` from `start_pose` for duration_s (default: the trajectory's duration).

    feedforward None: the controller's default. `motion`: the reference's speed profile limits.
    """
    geometry = DiffDriveGeometry(NOMINAL_RADIUS_M, TRACK_HALF_WIDTH_M, right_radius_multiplier=right_radius_multiplier)
    plant = Plant(right_wheel or WheelParams(), left_wheel or WheelParams(), TRACK_HALF_WIDTH_M, start_pose)
    odo = Odometry(geometry, *start_pose)
    ctrl = make_controller(controller, geometry, gains or {}, feedforward=feedforward, compensator=compensator)
    traj = parse_trajectory(trajectory).build(start_pose, motion)
    steps = round((duration_s if duration_s is not None else traj.duration_s) / dt_s)
    ref, err = Reference(), TrackingErrors()
    rows: list[tuple[float, ...]] = []
    prev_r = prev_l = 0.0
    for n in range(steps):
        ang_r = plant.right.encoder_angle_rad()
        ang_l = plant.left.encoder_angle_rad()
        odo.update(ang_r, ang_l)
        speed_r = (ang_r - prev_r) / dt_s if n else 0.0
        speed_l = (ang_l - prev_l) / dt_s if n else 0.0
        prev_r, prev_l = ang_r, ang_l
        t = n * dt_s
        traj.sample(t, ref, dt_s)
        pose = (odo.x_m, odo.y_m, odo.theta_rad)
        tracking_errors(odo.x_m, odo.y_m, odo.theta_rad, ref, err)
        if n == 0:
            ctrl.start(traj, pose, ang_r, ang_l)
        cmd_r, cmd_l = ctrl.update(dt_s, pose, ref, err, ang_r, ang_l, speed_r, speed_l)
        saturated = False
        if limiter is not None:
            res = limiter.apply(cmd_r, cmd_l, dt_s)
            assert res.fault is None, res.fault
            cmd_r, cmd_l, saturated = res.right_rad_s, res.left_rad_s, res.saturated
        ctrl.notify_applied(cmd_r, cmd_l)
        plant.set_wheel_command(cmd_r, cmd_l)
        rows.append(
            (t, *pose, plant.x_m, plant.y_m, plant.theta_rad, ref.x_m, ref.y_m, ref.theta_rad,
             err.along_track_m, err.cross_track_m, err.heading_rad, cmd_r, cmd_l, ref.v_m_s, ref.omega_rad_s, saturated)
        )  # fmt: skip
        plant.step(dt_s)
    a = np.asarray(rows)
    return RunResult(
        t_s=a[:, 0], odom=a[:, 1:4], truth=a[:, 4:7], ref=a[:, 7:10], along_m=a[:, 10], cross_m=a[:, 11],
        heading_rad=a[:, 12], cmd=a[:, 13:15], v_ref=a[:, 15], omega_ref=a[:, 16],
        saturated=a[:, 17] != 0.0, trajectory=traj,
    )  # fmt: skip
