"""The state machine's localization hooks (only with `localization.enabled`). Pure.

Kept apart from state_machine.py so the machine itself changes by a few calls: without a
Localizer (CoreParams.localization is None) none of this runs and the machine behaves as
before, byte for byte.
* `localize`: after odometry, the cycle's fixes; a new applied geometry reaches the controller,
  the limiter and the teleop/body-speed kinematics (the raw Odometry keeps the configured one:
  it is the uncalibrated reference published as odom_raw).
* `hold_while_lost`: in TRACKING, mode `lost` holds the robot and stops the trajectory's clock;
  when the filter re-acquires, the trajectory resumes where it stopped, re-anchored along its
  path at the fused pose (`localization.reanchor`, core/reanchor.py): the along-track part of the
  re-acquisition's jump moves the trajectory's clock instead of the robot. A stop's deceleration
  keeps its clock (zero wheels while lost), so the stop ends in IDLE as any stop does.
* `lost_wheel_speeds`: what a held robot is given: zero (the limiter decelerates), or, while the
  filter probes for its heading (heading-less source), the probe's straight run at the motion
  limits (never while stopping: a stop wins; outside TRACKING nothing asks, so it waits).
* `controller_wheel_angles`: the wheel angles the controller sees once the fused pose drives it.
  A controller that integrates wheel travel (the proposed one: its compensator's d_1 - d_2 is
  2 l_a times the heading change by the encoders) would otherwise hold the encoder heading
  against the fixes; the angles are shifted so that d_1 - d_2 (with the applied geometry) is
  2 l_a times the change of the controller's heading since the trajectory started. Their sum,
  and so the travel along the path, is unchanged. Controllers that ignore the angles are
  unaffected.
* `fill_localization`: the raw odometry and the localization status in the cycle's sample.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.core.reanchor import MIN_SPEED_M_S, Resume, along_track_m, reanchored_time_s
from wmr_drive.core.samples import CycleSample
from wmr_drive.core.state_machine_types import CycleInputs
from wmr_drive.core.trajectories import Reference

if TYPE_CHECKING:
    from wmr_drive.core.localization import Localizer
    from wmr_drive.core.state_machine import StateMachine

__all__ = ["fill_localization", "hold_while_lost", "localize", "lost_wheel_speeds", "ramp_reference", "reanchor"]


def localize(machine: StateMachine, loc: Localizer, inputs: CycleInputs, dt_s: float) -> None:
    """This cycle's fixes and rate limits; apply a changed geometry to the kinematics."""
    if loc.step(inputs.now_s, dt_s, inputs.fixes, machine.odometry.pose):
        apply_geometry(machine, loc.geometry)


def apply_geometry(machine: StateMachine, geometry: DiffDriveGeometry) -> None:
    machine.geometry = geometry
    machine.controller.geometry = geometry
    machine.limiter.geometry = geometry


def hold_while_lost(machine: StateMachine, loc: Localizer, now_s: float) -> bool:
    """True while the filter is lost: the trajectory's clock stands still (it resumes after)."""
    lost = loc.mode == "lost"
    freeze = lost and not machine.stopping
    since = machine.lost_since_s
    if freeze and since is None:
        machine.lost_since_s = now_s
    elif not freeze and since is not None:
        machine.trajectory_t0_s += now_s - since  # resume where the reference stopped
        machine.lost_since_s = None
        if not lost and loc.params.reanchor:
            reanchor(machine, loc, now_s)
    return lost


def reanchor(machine: StateMachine, loc: Localizer, now_s: float) -> None:
    """Re-acquired: move the trajectory's clock so that the reference is level with the fused pose;
    the rest of the jump (across the path) is absorbed at a rate tied to the path's speed."""
    traj = machine.trajectory
    if traj is None:
        return
    t_s = now_s - machine.trajectory_t0_s
    x_m, y_m, _ = loc.fused_pose
    t_new = reanchored_time_s(traj, t_s, x_m, y_m)
    speed_m_s = abs(traj.sample(t_new).v_m_s)
    if speed_m_s < MIN_SPEED_M_S:  # a reference at rest (at the start, the end, on the spot): as before
        return
    before, _, _ = along_track_m(traj, t_s, x_m, y_m)
    after, ux, uy = along_track_m(traj, t_new, x_m, y_m)
    machine.trajectory_t0_s -= t_new - t_s
    loc.reanchored(ux, uy, before - after, speed_m_s)
    # The held robot is at rest; the reference resumes from rest too, its clock ramped up to full
    # rate at the acceleration limit (ramp_reference), so the robot does not fall behind and chase it.
    loc.resume_ramp = Resume(traj, now_s, speed_m_s / machine.motion.accel_m_s2)


def ramp_reference(machine: StateMachine, loc: Localizer, ref: Reference, now_s: float, dt_s: float) -> None:
    """After a re-anchoring: the trajectory's clock runs at k = (now - resumed) / ramp of its rate
    (the robot starts from rest); the reference's speeds scaled by k, its acceleration that of the ramp."""
    resume = loc.resume_ramp
    if resume is None:
        return
    k = (now_s - resume.since_s) / resume.ramp_s
    if resume.trajectory is not machine.trajectory or machine.stopping or machine.lost_since_s is not None \
            or k >= 1.0:
        loc.resume_ramp = None  # done, or another trajectory, a stop, lost again (its clock stands still)
        return
    k = max(k, 0.0)
    machine.trajectory_t0_s += (1.0 - k) * dt_s  # the next cycle's reference advances k dt
    ref.a_m_s2 = k * k * ref.a_m_s2 + ref.v_m_s / resume.ramp_s
    ref.alpha_rad_s2 = k * k * ref.alpha_rad_s2 + ref.omega_rad_s / resume.ramp_s
    ref.v_m_s *= k
    ref.omega_rad_s *= k


def lost_wheel_speeds(machine: StateMachine, now_s: float) -> tuple[float, float]:
    """(right, left) wheel speeds [rad/s] while held lost: zero, or the heading probe's."""
    loc = machine.localizer
    if loc is None or machine.stopping:
        return 0.0, 0.0
    v_m_s = loc.probe_speed_m_s(now_s, machine.motion.accel_m_s2, machine.params.linear_speed_limit_m_s)
    return machine.geometry.inverse(v_m_s, 0.0) if v_m_s > 0.0 else (0.0, 0.0)


def controller_wheel_angles(machine: StateMachine, loc: Localizer, right_angle_rad: float,
                            left_angle_rad: float, theta_rad: float) -> tuple[float, float]:
    """(right, left) wheel angles [rad] for the controller: raw until the fused pose drives it."""
    start = machine.trajectory_start
    if not loc.controls or start is None:
        return right_angle_rad, left_angle_rad
    right0, left0, theta0 = start
    geo = machine.geometry
    r_r, r_l, la = geo.right_radius_m, geo.left_radius_m, geo.track_half_width_m
    by_encoders = r_r * (right_angle_rad - right0) - r_l * (left_angle_rad - left0)  # 2 l_a x heading change
    half = 0.5 * (2.0 * la * (theta_rad - theta0) - by_encoders)  # added to one wheel's travel, taken from the other
    return right_angle_rad + half / r_r, left_angle_rad - half / r_l


def fill_localization(machine: StateMachine, loc: Localizer, sample: CycleSample) -> None:
    odo = machine.odometry
    sample.odom_x_m, sample.odom_y_m, sample.odom_theta_rad = odo.x_m, odo.y_m, odo.theta_rad
    status = loc.status
    sample.pose_source = status.source
    sample.localization = status
