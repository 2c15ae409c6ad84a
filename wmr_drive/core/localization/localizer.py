"""What the state machine holds when localization is on: the estimator, and what reaches the controller. Pure.

# spec: calibration.md §1.1, §1.8 (large corrections), §1.9 (publish/apply).
* The estimator is predicted from the wheel angles of every odometry step and fed the fixes.
* The controller's pose: the raw odometry until the first fix initialises the filter, then the
  fused pose; with a calibration applied from the start (Prior.apply_*: loaded from the state
  file with small saved sigmas), the estimator's pose from the start (its dead reckoning with that
  calibration until the first fix). A jump of the fused pose (a fix after an outage, a re-acquisition, the switch from
  odometry to the fix frame) reaches the controller at most max_correction_m_per_s /
  max_correction_rad_per_s: the jump is held as an offset that decays at those rates.
* The kinematics' geometry: the configured one until sigma(C_r), sigma(C_l) are below
  apply_max_sigma_multiplier (l_a: sigma below apply_max_sigma_track_fraction x l_a); the target
  is re-read at most every apply_period_s and the applied values move toward it at most
  apply_max_step_per_s (l_a: x l_a) per second, so the commands never step. Once applied, a
  value is held (not reverted) while its sigma is above the threshold again.
* After a re-acquisition the state machine re-anchors the reference along its path at the fused
  pose (core/reanchor.py, `reanchored`): the along-track part of the held offset is dropped, the
  rest is absorbed at reanchor_lateral_fraction x the path's speed.
* A source whose clock is not synchronised (`source_clock: unsynchronised`): each fix that carries
  its own stamp and its arrival time is re-stamped on the loop clock (clock.ClockOffset) before
  the estimator sees it, so lock-step and Zenoh fixes are treated alike.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

from wmr_drive.core.angles import wrap_to_pi
from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.core.localization.clock import ClockOffset
from wmr_drive.core.localization.ekf import CL, CR, LA
from wmr_drive.core.localization.estimator import Estimator
from wmr_drive.core.localization.fix import PoseFix
from wmr_drive.core.localization.params import LocalizationParams
from wmr_drive.core.reanchor import Resume

__all__ = ["LocalizationStatus", "Localizer"]

Pose = tuple[float, float, float]
_MIN_ABSORB_M_PER_S = 0.005  # a re-anchored jump is absorbed at least this fast


@dataclass(slots=True)
class LocalizationStatus:
    """One cycle's localization figures, a new one per cycle, published by reference with the cycle's
    sample and never written again (not frozen only because a frozen dataclass costs ~10 µs to build)."""

    mode: str  # fused | dead_reckoning | lost
    source: str  # the controller's pose: fused | odometry
    right_radius_multiplier: float  # estimated C_r
    right_radius_multiplier_sigma: float
    left_radius_multiplier: float  # estimated C_l
    left_radius_multiplier_sigma: float
    track_half_width_m: float  # estimated l_a
    track_half_width_sigma_m: float
    applied_right_radius_multiplier: float  # what the kinematics use now
    applied_left_radius_multiplier: float
    applied_track_half_width_m: float
    nis_per_dof: float  # the last accepted fix's normalised innovation squared / dof (NaN: none yet)
    nis_per_dof_recent: float  # its exponential average over about 20 fixes
    accepted: int
    rejected: int
    too_old: int
    out_of_range: int
    clamped: int
    reacquired: int
    guard_holds: int
    failed: int  # fixes that raised a numerical error (dropped; never expected)
    last_fix_age_s: float | None  # since the newest accepted fix's capture [s]; None: never
    distance_m: float  # wheel travel since start [m]
    distance_since_fix_m: float  # wheel travel since the newest accepted fix [m]
    probing: bool = False  # mode lost, the heading probe under way (heading-less source)
    probes: int = 0  # heading probes started
    probe_failures: int = 0  # probes that gave no heading (too few fixes, too short a track)
    lost_reason: str | None = None  # why lost, or what the probe does (None when not lost)
    clock_offset_s: float | None = None  # unsynchronised source: loop clock minus its clock [s]; None: n/a
    clock_offset_fixes: int = 0  # the fixes that estimate is the minimum over (its window)
    before_start: int = 0  # fixes dropped before the first wheel reading (start-up; not too_old)
    acquiring: bool = False  # start-up: fixes came, not yet initial_fixes that agree (no first pose yet)
    reanchors: int = 0  # re-acquisitions after which the reference was re-anchored along its path
    reanchor_m: float = 0.0  # the last one's shift of the reference along the path [m] (+: forward)


class Localizer:
    """The estimator plus the rate limits between it and the controller."""

    def __init__(self, params: LocalizationParams, configured: DiffDriveGeometry, start_pose: Pose) -> None:
        self.params = params
        self.configured = configured
        self.estimator = Estimator(params, start_pose)
        self.clock = (ClockOffset(params.clock_window_s, params.min_latency_s)
                      if params.source_clock == "unsynchronised" else None)
        pr = params.prior
        r = pr.right_radius_multiplier if pr.apply_multipliers else configured.right_radius_multiplier
        lm = pr.left_radius_multiplier if pr.apply_multipliers else configured.left_radius_multiplier
        a = pr.track_half_width_m if pr.apply_track else configured.track_half_width_m
        self.geometry = DiffDriveGeometry(configured.wheel_radius_m, a, r, lm)  # applied to the kinematics
        self._geometry_pending = self.geometry != configured  # handed to the kinematics at the first step
        self._target = (r, lm, a)
        self._next_target_s = -math.inf
        self._angles: tuple[float, float] | None = None
        self._offset = (0.0, 0.0, 0.0)  # controller pose minus fused pose [m, m, rad]
        # With a calibration applied from the start, the estimator's dead reckoning (its parameters
        # are that calibration) drives the controller from the start; else the raw odometry until
        # the first fix, so that without fixes and without a state file nothing changes.
        self._dead_reckons_at_start = pr.apply_multipliers or pr.apply_track
        self.controls = self._dead_reckons_at_start  # the estimator's pose drives the controller
        self.reanchors, self.reanchor_m = 0, 0.0
        self._absorb_m_per_s: float | None = None  # after a re-anchoring: the slower rate [m/s]
        self.resume_ramp: Resume | None = None  # after a re-anchoring: how the trajectory resumes (the machine's)
        self.status = self._status(0.0, start_pose)

    # ------------------------------------------------------------------ inputs
    def on_wheels(self, now_s: float, right_angle_rad: float, left_angle_rad: float) -> None:
        """The wheel angles [rad] of an odometry step at now_s: one prediction (the first one seeds)."""
        previous = self._angles
        self._angles = (right_angle_rad, left_angle_rad)
        radius = self.params.wheel_radius_m
        if previous is None:
            self.estimator.predict(now_s, 0.0, 0.0)  # anchors the history in time
            return
        self.estimator.predict(now_s, radius * (right_angle_rad - previous[0]), radius * (left_angle_rad - previous[1]))

    def reseed(self) -> None:
        """The drives restarted their positions: the next angles only seed (as Odometry.reseed)."""
        self._angles = None

    def step(self, now_s: float, dt_s: float, fixes: Sequence[PoseFix], odometry_pose: Pose) -> bool:
        """Apply this cycle's fixes and advance the rate limits; True when `geometry` changed."""
        est = self.estimator
        before = (est.x[0], est.x[1], est.x[2])
        for fix in fixes:
            try:
                est.apply_fix(self._on_loop_clock(fix))
            except (ArithmeticError, ValueError):  # a degenerate fix must never stop the control loop
                est.counters["failed"] += 1
        try:
            probed = est.tick_probe(now_s) is not None
        except (ArithmeticError, ValueError):  # as for a fix: dropped (the probe too), the loop runs on
            est.probe, probed = None, False
            est.counters["failed"] += 1
        fused = (est.x[0], est.x[1], est.x[2])
        if est.initialized and not self.controls:
            self.controls = True  # from the odometry frame to the fix frame, without a jump
            self._offset = (odometry_pose[0] - fused[0], odometry_pose[1] - fused[1],
                            wrap_to_pi(odometry_pose[2] - fused[2]))
        elif self.controls and (fixes or probed):
            ox, oy, oth = self._offset
            self._offset = (ox - (fused[0] - before[0]), oy - (fused[1] - before[1]), oth - (fused[2] - before[2]))
        self._decay_offset(dt_s)
        changed = self._ramp_geometry(now_s, dt_s) if est.initialized else False
        if self._geometry_pending:
            self._geometry_pending, changed = False, True
        self.status = self._status(now_s, odometry_pose)
        return changed

    def set_pose(self, x_m: float, y_m: float, theta_rad: float) -> None:
        """The operator set the pose: the controller is back on odometry until the next fix (on the
        estimator's dead reckoning, set to that pose, when a calibration was applied from the start)."""
        self.estimator.set_pose(x_m, y_m, theta_rad)
        self.controls = self._dead_reckons_at_start
        self._offset = (0.0, 0.0, 0.0)
        self.status = dataclasses.replace(self.status, source="fused" if self.controls else "odometry",
                                          mode=self.estimator.mode(-math.inf))

    def probe_speed_m_s(self, now_s: float, accel_m_s2: float, max_speed_m_s: float) -> float:
        """The heading probe's forward speed now [m/s]: 0 without a probe or once it is done."""
        probe = self.estimator.probe
        return 0.0 if probe is None else probe.speed(now_s, self.estimator.dist_m, accel_m_s2, max_speed_m_s)

    def _on_loop_clock(self, fix: PoseFix) -> PoseFix:
        """The fix with its source's stamp moved to the loop clock (unsynchronised source only)."""
        if self.clock is None or fix.t_arrival_s is None:
            return fix
        if not (math.isfinite(fix.t_capture_s) and math.isfinite(fix.t_arrival_s)):
            return dataclasses.replace(fix, t_capture_s=math.nan)  # the estimator counts it out_of_range
        return dataclasses.replace(fix, t_capture_s=self.clock.stamp(fix.source, fix.t_capture_s, fix.t_arrival_s))

    # ------------------------------------------------------------------ outputs
    def pose(self, odometry_pose: Pose) -> Pose:
        """The pose the controller uses [m, m, rad]."""
        if not self.controls:
            return odometry_pose
        x = self.estimator.x
        ox, oy, oth = self._offset
        return (x[0] + ox, x[1] + oy, x[2] + oth)

    @property
    def mode(self) -> str:
        return self.status.mode

    @property
    def fused_pose(self) -> Pose:
        """The estimator's pose [m, m, rad] (without the offset that is still being absorbed)."""
        x = self.estimator.x
        return (x[0], x[1], x[2])

    def reanchored(self, ux: float, uy: float, shift_m: float, path_speed_m_s: float) -> None:
        """The reference was moved shift_m [m] along the path (direction (ux, uy), unit): the part of the
        held position offset along it is dropped (the reference took it); the rest (across the path)
        is absorbed at reanchor_lateral_fraction x the path's speed [m/s] (in reanchor_lateral_max_s at
        the most) until it is gone."""
        ox, oy, oth = self._offset
        along = ox * ux + oy * uy
        self._offset = (ox - along * ux, oy - along * uy, oth)
        # Tied to the path's speed, but within reanchor_lateral_max_s: a robot far off its path returns in bounded time.
        prm = self.params
        self._absorb_m_per_s = max(prm.reanchor_lateral_fraction * path_speed_m_s,
                                   math.hypot(*self._offset[:2]) / prm.reanchor_lateral_max_s, _MIN_ABSORB_M_PER_S)
        self.reanchors += 1
        self.reanchor_m = shift_m
        self.status = dataclasses.replace(self.status, reanchors=self.reanchors, reanchor_m=shift_m)

    # ------------------------------------------------------------------ rate limits
    def _decay_offset(self, dt_s: float) -> None:
        ox, oy, oth = self._offset
        if ox == 0.0 and oy == 0.0 and oth == 0.0:
            return
        rate = self.params.max_correction_m_per_s if self._absorb_m_per_s is None else self._absorb_m_per_s
        step_m = rate * dt_s
        norm = math.hypot(ox, oy)
        scale = 0.0 if norm <= step_m else 1.0 - step_m / norm
        if scale == 0.0:
            self._absorb_m_per_s = None  # absorbed: later jumps at max_correction_m_per_s again
        step_rad = self.params.max_correction_rad_per_s * dt_s
        oth = 0.0 if abs(oth) <= step_rad else oth - math.copysign(step_rad, oth)
        self._offset = (ox * scale, oy * scale, oth)

    def _ramp_geometry(self, now_s: float, dt_s: float) -> bool:
        prm = self.params
        est = self.estimator
        if now_s >= self._next_target_s:
            self._next_target_s = now_s + prm.apply_period_s
            t_r, t_l, t_a = self._target
            if max(est.sigma(CR), est.sigma(CL)) < prm.apply_max_sigma_multiplier:
                t_r, t_l = est.x[CR], est.x[CL]
            if est.sigma(LA) < prm.apply_max_sigma_track_fraction * prm.track_half_width_m:
                t_a = est.x[LA]
            self._target = (t_r, t_l, t_a)
        geo = self.geometry
        step = prm.apply_max_step_per_s * dt_s
        new_r = _toward(geo.right_radius_multiplier, self._target[0], step)
        new_l = _toward(geo.left_radius_multiplier, self._target[1], step)
        new_a = _toward(geo.track_half_width_m, self._target[2], step * prm.track_half_width_m)
        if (new_r, new_l, new_a) == (geo.right_radius_multiplier, geo.left_radius_multiplier, geo.track_half_width_m):
            return False
        self.geometry = DiffDriveGeometry(geo.wheel_radius_m, new_a, new_r, new_l)
        return True

    def _status(self, now_s: float, odometry_pose: Pose) -> LocalizationStatus:
        est = self.estimator
        geo = self.geometry
        c = est.counters
        last = est.last_fix_t_s
        return LocalizationStatus(
            mode=est.mode(now_s), source="fused" if self.controls else "odometry",
            right_radius_multiplier=est.x[CR], right_radius_multiplier_sigma=est.sigma(CR),
            left_radius_multiplier=est.x[CL], left_radius_multiplier_sigma=est.sigma(CL),
            track_half_width_m=est.x[LA], track_half_width_sigma_m=est.sigma(LA),
            applied_right_radius_multiplier=geo.right_radius_multiplier,
            applied_left_radius_multiplier=geo.left_radius_multiplier,
            applied_track_half_width_m=geo.track_half_width_m,
            nis_per_dof=est.nis_per_dof, nis_per_dof_recent=est.nis_per_dof_recent,
            accepted=c["accepted"], rejected=c["rejected"], too_old=c["too_old"], out_of_range=c["out_of_range"],
            clamped=c["clamped"], reacquired=c["reacquired"], guard_holds=c["guard_holds"], failed=c["failed"],
            last_fix_age_s=None if last is None else now_s - last,
            distance_m=est.dist_m, distance_since_fix_m=est.distance_since_fix_m, before_start=c["before_start"],
            probing=est.probe is not None, probes=c["probes"], probe_failures=c["probe_failures"],
            lost_reason=est.lost_reason if est.lost else None,
            clock_offset_s=None if self.clock is None else self.clock.offset_s(),
            clock_offset_fixes=0 if self.clock is None else self.clock.samples(), acquiring=est.acquiring,
            reanchors=self.reanchors, reanchor_m=self.reanchor_m,
        )


def _toward(value: float, target: float, step: float) -> float:
    if abs(target - value) <= step:
        return target
    return value + math.copysign(step, target - value)
