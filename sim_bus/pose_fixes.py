"""A simulated external pose reference (motion capture, AprilTags, UWB, RTK GNSS) fed by ground truth.

Every 1 / rate_hz [s] from start_s (+ phase_s) until stop_s, the source "captures" the pose of a
marker at `lever_arm_m` (x forward, y left, in the robot frame) from the plant's true pose, and
delivers it latency_s + U(-jitter_s, +jitter_s) later (never before the capture; with a large
jitter fixes arrive out of order). The reported position is in the reference's own frame: scaled
by frame_scale about its origin (a mis-surveyed frame) plus N(0, sigma_xy_m^2) per axis; the
heading (when sigma_theta_rad is set) plus N(0, sigma_theta_rad^2). With probability
outlier_fraction a fix is an outlier: its position moved by outlier_m [m] in a random direction
(a mis-detection). The first first_offset_count fixes are moved by first_offset_m (a misdetected
tag at start-up); from simulated time frame_shift.at_s on, every fix is reported in a shifted
frame: its position rotated by frame_shift.theta_rad about the frame's origin, then moved by
(x_m, y_m), its heading plus theta_rad (the reference re-surveyed, a map re-anchored). The stamp
is the capture instant on the source's clock: simulated time plus clock_offset_s (an
unsynchronised source). Its reported sigmas are std_xy_m / std_theta_rad (default: the true
ones; set them to mis-state the noise).

The source never sees the plant: the robot hands it (t, pose) after every plant step and it
interpolates the capture instants between the two samples around them (a step is <= 10 ms; the
linear interpolation is off by v * omega * dt^2 / 8, micrometres). Units: m, rad, s. Seeded.
"""

from __future__ import annotations

import heapq
import itertools
import math
import random
from dataclasses import dataclass

Pose = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class FrameShift:
    """From capture time at_s [s] on, fixes are rotated by theta_rad about the origin, then moved by (x_m, y_m)."""

    at_s: float
    x_m: float = 0.0
    y_m: float = 0.0
    theta_rad: float = 0.0

    def __post_init__(self) -> None:
        for name in ("at_s", "x_m", "y_m", "theta_rad"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ValueError(f"pose_fixes.frame_shift.{name}: expected a finite number, got {value!r}")

    def apply(self, x_m: float, y_m: float) -> tuple[float, float]:
        c, s = math.cos(self.theta_rad), math.sin(self.theta_rad)
        return (c * x_m - s * y_m + self.x_m, s * x_m + c * y_m + self.y_m)


@dataclass(frozen=True, slots=True)
class PoseFixParams:
    """The simulated fix source (see the module docstring for each field's meaning)."""

    rate_hz: float = 5.0
    sigma_xy_m: float = 0.01
    sigma_theta_rad: float | None = None  # None: position-only fixes (GNSS, UWB, a single tag)
    latency_s: float = 0.1
    jitter_s: float = 0.0
    clock_offset_s: float = 0.0
    outlier_fraction: float = 0.0
    outlier_m: float = 0.5
    start_s: float = 0.0
    stop_s: float = math.inf
    lever_arm_m: tuple[float, float] = (0.0, 0.0)
    frame_scale: float = 1.0
    phase_s: float = 0.0  # capture instants start_s + phase_s + k / rate_hz (not on the control ticks)
    std_xy_m: float | None = None  # reported sigma; None: sigma_xy_m
    std_theta_rad: float | None = None  # reported sigma; None: sigma_theta_rad
    source: str = "sim"
    seed: int = 0
    first_offset_m: tuple[float, float] = (0.0, 0.0)  # added to the first first_offset_count fixes [m]
    first_offset_count: int = 0
    frame_shift: FrameShift | None = None

    def __post_init__(self) -> None:
        positive = {"rate_hz": self.rate_hz, "frame_scale": self.frame_scale}
        non_negative = {"sigma_xy_m": self.sigma_xy_m, "latency_s": self.latency_s, "jitter_s": self.jitter_s,
                        "outlier_m": self.outlier_m, "start_s": self.start_s, "phase_s": self.phase_s}
        for name, value in positive.items():
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"pose_fixes.{name}: expected a finite number > 0, got {value!r}")
        for name, value in non_negative.items():
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"pose_fixes.{name}: expected a finite number >= 0, got {value!r}")
        if not 0.0 <= self.outlier_fraction <= 1.0:
            raise ValueError(f"pose_fixes.outlier_fraction: expected a fraction in [0, 1], "
                             f"got {self.outlier_fraction!r}")
        if self.sigma_theta_rad is not None and not (math.isfinite(self.sigma_theta_rad) and self.sigma_theta_rad >= 0):
            raise ValueError(f"pose_fixes.sigma_theta_rad: expected >= 0 or None, got {self.sigma_theta_rad!r}")
        if not math.isfinite(self.clock_offset_s):
            raise ValueError(f"pose_fixes.clock_offset_s: expected a finite number, got {self.clock_offset_s!r}")
        if self.first_offset_count < 0 or not all(math.isfinite(v) for v in self.first_offset_m):
            raise ValueError(f"pose_fixes.first_offset_m/first_offset_count: expected finite metres and a count >= 0, "
                             f"got {self.first_offset_m!r}, {self.first_offset_count!r}")
        if not self.stop_s > self.start_s:
            raise ValueError(f"pose_fixes.stop_s: expected > start_s {self.start_s!r}, got {self.stop_s!r}")


@dataclass(frozen=True, slots=True)
class SimFix:
    """One delivered fix: the marker pose in the reference frame, stamped on the source's clock.

    t_capture_s: capture instant [s, simulated time + clock_offset_s]; t_release_s: when it
    arrives [s, simulated time]; true_capture_s: the real capture instant [s, simulated time].
    """

    x_m: float
    y_m: float
    theta_rad: float | None
    t_capture_s: float
    std_xy_m: float
    std_theta_rad: float | None
    source: str
    t_release_s: float
    true_capture_s: float
    outlier: bool


class PoseFixSource:
    """Captures fixes from the (t, true pose) samples it is given; releases them after their latency."""

    def __init__(self, params: PoseFixParams) -> None:
        self.params = params
        self._rng = random.Random(f"pose_fixes:{params.seed}")
        self._k = 0  # index of the next capture instant
        self._last: tuple[float, Pose] | None = None
        self._queue: list[tuple[float, int, SimFix]] = []  # (release time, order, fix)
        self._order = itertools.count()
        self.captured = 0
        self.outliers = 0

    def _capture_time(self, k: int) -> float:
        p = self.params
        return p.start_s + p.phase_s + k / p.rate_hz

    def observe(self, t_s: float, pose: Pose) -> None:
        """The true pose (x_m, y_m, theta_rad unwrapped) at simulated time t_s [s], t_s increasing."""
        last = self._last
        self._last = (t_s, pose)
        if last is None:
            # The first sample: captures at or before it see this pose (the robot stood still before).
            last = (t_s, pose)
        t0, p0 = last
        while True:
            tc = self._capture_time(self._k)
            if tc > t_s or tc >= self.params.stop_s:
                return
            self._k += 1
            f = 0.0 if t_s <= t0 or tc <= t0 else (tc - t0) / (t_s - t0)
            truth = (p0[0] + f * (pose[0] - p0[0]), p0[1] + f * (pose[1] - p0[1]), p0[2] + f * (pose[2] - p0[2]))
            self._capture(tc, truth)

    def moved(self, t_s: float, pose: Pose) -> None:
        """The robot was put at `pose` at t_s [s] (a jump, not a motion): no capture interpolates across it."""
        self.observe(t_s, self._last[1] if self._last is not None else pose)
        self._last = (t_s, pose)

    def _capture(self, tc: float, truth: Pose) -> None:
        p, rng = self.params, self._rng
        x, y, th = truth
        dx, dy = p.lever_arm_m
        c, s = math.cos(th), math.sin(th)
        mx, my = x + dx * c - dy * s, y + dx * s + dy * c
        # Draws in a fixed order per fix, whatever the options: one seed gives one noise sequence.
        nx, ny, nth = rng.gauss(0.0, 1.0), rng.gauss(0.0, 1.0), rng.gauss(0.0, 1.0)
        is_outlier = rng.random() < p.outlier_fraction
        direction = rng.uniform(-math.pi, math.pi)
        jitter = rng.uniform(-p.jitter_s, p.jitter_s) if p.jitter_s > 0.0 else 0.0
        zx, zy = p.frame_scale * mx, p.frame_scale * my
        shift = p.frame_shift
        if shift is not None and tc >= shift.at_s:
            zx, zy = shift.apply(zx, zy)
            th += shift.theta_rad
        zx += p.sigma_xy_m * nx
        zy += p.sigma_xy_m * ny
        if self.captured < p.first_offset_count:
            zx += p.first_offset_m[0]
            zy += p.first_offset_m[1]
        if is_outlier:
            zx += p.outlier_m * math.cos(direction)
            zy += p.outlier_m * math.sin(direction)
            self.outliers += 1
        zth = None if p.sigma_theta_rad is None else math.atan2(math.sin(th + p.sigma_theta_rad * nth),
                                                                 math.cos(th + p.sigma_theta_rad * nth))
        release = tc + max(0.0, p.latency_s + jitter)
        fix = SimFix(
            x_m=zx, y_m=zy, theta_rad=zth, t_capture_s=tc + p.clock_offset_s,
            std_xy_m=p.sigma_xy_m if p.std_xy_m is None else p.std_xy_m,
            std_theta_rad=p.sigma_theta_rad if p.std_theta_rad is None else p.std_theta_rad,
            source=p.source, t_release_s=release, true_capture_s=tc, outlier=is_outlier,
        )
        self.captured += 1
        heapq.heappush(self._queue, (release, next(self._order), fix))

    def take_due(self, t_s: float) -> list[SimFix]:
        """The fixes released at or before t_s [s], in order of arrival."""
        out: list[SimFix] = []
        while self._queue and self._queue[0][0] <= t_s + 1e-9:
            out.append(heapq.heappop(self._queue)[2])
        return out
