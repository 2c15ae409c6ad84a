"""The heading probe after a loss with a heading-less source: a short straight move, the heading
from the fix track. Pure (time and travel come in as arguments).

# spec: calibration.md §1.6 (atan2 of the fix track, sigma ~ sqrt(2) sigma_xy / distance), §1.8 (Lost).
A position-only source re-acquires the position, not the heading: if the robot was turned while
lost, resuming on the filter's own heading drives it off and the filter is lost again. So the
robot first drives `probe_distance_m` straight ahead; every fix meanwhile is kept with the
filter's dead-reckoned pose at its capture time (the filter takes no fix while probing, so that
track is the encoders' alone). The heading correction is the rotation that best fits the
encoders' track onto the fix track (least squares about the centroids): for a straight probe,
the direction of the least-squares line through the fixes minus that of the encoders' track,
i.e. the encoders' own heading change during the probe is taken out. A fix more than
PROBE_OUTLIER_SIGMAS off the fitted track is dropped once; fewer than PROBE_MIN_FIXES fixes, or a
track shorter than PROBE_MIN_TRACK_FRACTION x probe_distance_m, fails: the robot holds, lost.

Phases: waiting (created; nobody drives it: IDLE), driving (since the state machine first asked
for its speed), done (travel reached; or the machine stopped asking for _NOT_ASKED_S: a stop, an
e-stop, a fault; or given up after give_up_s of driving), then it is evaluated at the first fix
captured after `done`, or history_s after it (the estimator's tick_probe).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from wmr_drive.core.localization.fix import PoseFix

__all__ = ["PROBE_MIN_FIXES", "Probe", "ProbeFit", "TrackPoint", "fit_heading", "probe_speed_m_s"]

PROBE_MIN_FIXES = 3
PROBE_MIN_TRACK_FRACTION = 0.5  # a fix track shorter than this x probe_distance_m is too short
PROBE_OUTLIER_SIGMAS = 4.0
PROBE_MAX_POINTS = 100  # a probe that waits (IDLE) keeps only the newest fixes
_GIVE_UP_FACTOR = 2.0  # driving gives up after this x the nominal duration, plus _GIVE_UP_EXTRA_S
_GIVE_UP_EXTRA_S = 2.0
_NOT_ASKED_S = 0.25  # a probe whose speed nobody asked for this long was stopped: it ends there


@dataclass(frozen=True, slots=True)
class TrackPoint:
    """One fix during the probe and the filter's dead-reckoned axle pose at its capture time."""

    t_s: float
    fix_x_m: float
    fix_y_m: float
    std_xy_m: float
    pred_x_m: float
    pred_y_m: float
    pred_theta_rad: float


@dataclass(frozen=True, slots=True)
class ProbeFit:
    """Rotate the dead-reckoned pose by correction_rad about the encoders' track centroid onto the fixes'."""

    correction_rad: float
    sigma_rad: float
    track_m: float  # length of the fix track along its direction [m]
    fixes_used: int
    fix_centroid: tuple[float, float]  # axle positions from the fixes [m]
    pred_centroid: tuple[float, float]  # the encoders' positions at the same instants [m]

    def pose(self, pred_x_m: float, pred_y_m: float, pred_theta_rad: float) -> tuple[float, float, float]:
        """A dead-reckoned pose of the probe's track, corrected [m, m, rad]."""
        c, s = math.cos(self.correction_rad), math.sin(self.correction_rad)
        dx, dy = pred_x_m - self.pred_centroid[0], pred_y_m - self.pred_centroid[1]
        return (self.fix_centroid[0] + c * dx - s * dy, self.fix_centroid[1] + s * dx + c * dy,
                pred_theta_rad + self.correction_rad)


@dataclass(slots=True)
class Probe:
    """One probe's progress: travel [m] is the filter's mean wheel travel (dist_m)."""

    distance_m: float
    speed_m_s: float
    start_travel_m: float
    points: list[TrackPoint] = field(default_factory=list)
    drive_since_s: float | None = None
    asked_s: float = -math.inf  # the last time its speed was asked for
    done_s: float | None = None

    @property
    def give_up_s(self) -> float:
        return _GIVE_UP_FACTOR * self.distance_m / self.speed_m_s + _GIVE_UP_EXTRA_S

    def add(self, point: TrackPoint) -> None:
        self.points.append(point)
        del self.points[:-PROBE_MAX_POINTS]

    def advance(self, now_s: float, travel_m: float) -> None:
        """Done once the wheels rolled distance_m (whoever drove them) or driving took too long."""
        if self.done_s is not None:
            return
        since = self.drive_since_s
        stopped = since is not None and (now_s - since > self.give_up_s or now_s - self.asked_s > _NOT_ASKED_S)
        if travel_m - self.start_travel_m >= self.distance_m or stopped:
            self.done_s = now_s

    def settled(self, now_s: float, travel_m: float, settle_s: float) -> bool:
        """Done (see advance) and settle_s [s] passed since: evaluate without waiting for a fix."""
        self.advance(now_s, travel_m)
        return self.done_s is not None and now_s >= self.done_s + settle_s

    def result(self, pose_now: tuple[float, float, float], now_s: float, lever_arm_m: tuple[float, float],
               yaw_offset_rad: float) -> PoseFix | str:
        """The re-initialisation: the dead-reckoned pose now [m, m, rad] corrected, as a fix with the heading
        (in the fix frame, yaw offset added) and its sigma; or why there is none (a sentence)."""
        fit = fit_heading(self.points, lever_arm_m, PROBE_MIN_TRACK_FRACTION * self.distance_m)
        if isinstance(fit, str):
            return fit
        x, y, theta = fit.pose(*pose_now)
        std_xy = max(p.std_xy_m for p in self.points)
        return PoseFix(x, y, theta + yaw_offset_rad, now_s, std_xy, fit.sigma_rad, "probe")

    def speed(self, now_s: float, travel_m: float, accel_m_s2: float, max_speed_m_s: float) -> float:
        """The forward speed to drive now [m/s] (0 once done); the first call starts the drive."""
        self.advance(now_s, travel_m)
        if self.done_s is not None:
            return 0.0
        if self.drive_since_s is None:
            self.drive_since_s = now_s
        self.asked_s = now_s
        left_m = self.distance_m - (travel_m - self.start_travel_m)
        return probe_speed_m_s(left_m, now_s - self.drive_since_s, min(self.speed_m_s, max_speed_m_s), accel_m_s2)


def probe_speed_m_s(left_m: float, elapsed_s: float, cruise_m_s: float, accel_m_s2: float) -> float:
    """Trapezoidal profile [m/s]: up at accel_m_s2 from the start, cruise, down to rest at the end."""
    if left_m <= 0.0:
        return 0.0
    return max(0.0, min(cruise_m_s, accel_m_s2 * elapsed_s, math.sqrt(2.0 * accel_m_s2 * left_m)))


def fit_heading(points: list[TrackPoint], lever_arm_m: tuple[float, float], min_track_m: float) -> ProbeFit | str:
    """The heading correction from the probe's fixes, or why there is none (a sentence)."""
    if len(points) < PROBE_MIN_FIXES:
        return f"probe failed: {len(points)} fixes during the probe (< {PROBE_MIN_FIXES})"
    used = sorted(points, key=lambda p: p.t_s)  # fixes may arrive out of order
    fit = _fit(used, _fit(used, 0.0, lever_arm_m).correction_rad, lever_arm_m)  # lever arm: corrected heading
    while True:  # drop the worst fix while it is an outlier, one at a time (an outlier skews the fit)
        worst = max(range(len(used)), key=lambda i: _residual(fit, used[i], lever_arm_m) / used[i].std_xy_m)
        if _residual(fit, used[worst], lever_arm_m) <= PROBE_OUTLIER_SIGMAS * used[worst].std_xy_m:
            break
        if len(used) <= PROBE_MIN_FIXES or 2 * (len(used) - 1) < len(points):
            return f"probe failed: the fixes do not follow the wheels ({len(used)} of {len(points)} left)"
        used = used[:worst] + used[worst + 1:]
        fit = _fit(used, fit.correction_rad, lever_arm_m)
    if fit.track_m < min_track_m:
        return f"probe failed: fix track {fit.track_m:.3f} m (< {min_track_m:.3f} m)"
    return fit


def _fit(points: list[TrackPoint], correction_rad: float, lever_arm_m: tuple[float, float]) -> ProbeFit:
    """One least-squares rotation fit; the fixes' axle positions use the heading corrected by correction_rad."""
    axle = [_axle(p, correction_rad, lever_arm_m) for p in points]
    n = len(points)
    fx, fy = sum(a[0] for a in axle) / n, sum(a[1] for a in axle) / n
    px, py = sum(p.pred_x_m for p in points) / n, sum(p.pred_y_m for p in points) / n
    cross = dot = 0.0
    for p, (ax, ay) in zip(points, axle, strict=True):
        ux, uy, vx, vy = p.pred_x_m - px, p.pred_y_m - py, ax - fx, ay - fy
        cross += ux * vy - uy * vx
        dot += ux * vx + uy * vy
    phi = math.atan2(cross, dot)
    half = max(1, n // 2)  # the track's direction: from the first half's fixes to the last half's
    heading = math.atan2(sum(a[1] for a in axle[-half:]) - sum(a[1] for a in axle[:half]),
                         sum(a[0] for a in axle[-half:]) - sum(a[0] for a in axle[:half]))
    along = [(ax - fx) * math.cos(heading) + (ay - fy) * math.sin(heading) for ax, ay in axle]
    track_m = max(along) - min(along)
    sigma = math.sqrt(2.0) * max(p.std_xy_m for p in points) / track_m if track_m > 0.0 else math.inf
    return ProbeFit(phi, sigma, track_m, n, (fx, fy), (px, py))


def _axle(p: TrackPoint, correction_rad: float, lever_arm_m: tuple[float, float]) -> tuple[float, float]:
    theta = p.pred_theta_rad + correction_rad
    c, s = math.cos(theta), math.sin(theta)
    dx, dy = lever_arm_m
    return (p.fix_x_m - dx * c + dy * s, p.fix_y_m - dx * s - dy * c)


def _residual(fit: ProbeFit, p: TrackPoint, lever_arm_m: tuple[float, float]) -> float:
    x, y, _ = fit.pose(p.pred_x_m, p.pred_y_m, p.pred_theta_rad)
    ax, ay = _axle(p, fit.correction_rad, lever_arm_m)
    return math.hypot(ax - x, ay - y)
