"""A synthetic robot for the estimator's tests: true wheels and track, encoder increments, pose fixes.

The truth integrates exact arcs of the true rim travels (C_true R dphi plus wheel noise of
variance k_w per metre), so the filter's midpoint model and noise are approximations of it, not
copies; fixes are the true pose of the fix point plus Gaussian noise, delivered after a latency.
Everything is seeded: a test that fails, fails the same way every time.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable
from dataclasses import dataclass, field

from wmr_drive.core.localization import Estimator, LocalizationParams, PoseFix, Prior

R_M = 0.11  # nominal wheel radius (paper Table I)
LA_M = 0.32  # nominal half track
WORN_RIGHT = 0.09 / 0.11  # the paper's worn right wheel: C_r = 0.818


def params(**overrides: object) -> LocalizationParams:
    prior = overrides.pop("prior", Prior(1.0, 1.0, LA_M))
    return LocalizationParams(R_M, LA_M, prior, **overrides)  # type: ignore[arg-type]


@dataclass
class Drive:
    """True robot state and what its sensors give; `step` returns the tick's nominal rim travels."""

    c_r: float = WORN_RIGHT
    c_l: float = 1.0
    la_m: float = LA_M
    wheel_noise_m: float = 2.5e-5
    seed: int = 0
    dt_s: float = 0.01
    x_m: float = 0.0
    y_m: float = 0.0
    theta_rad: float = 0.0
    t_s: float = 0.0
    rng: random.Random = field(init=False)
    trail: list[tuple[float, float, float, float]] = field(default_factory=list)  # (t, x, y, theta)

    def __post_init__(self) -> None:
        self.rng = random.Random(self.seed)

    def step(self, v_m_s: float, omega_rad_s: float) -> tuple[float, float]:
        """Drive one tick at body speeds (v, omega) [m/s, rad/s]; the nominal rim travels R dphi [m]."""
        rim_r = (v_m_s + self.la_m * omega_rad_s) * self.dt_s  # true rim travel wanted
        rim_l = (v_m_s - self.la_m * omega_rad_s) * self.dt_s
        noisy_r = rim_r + self.rng.gauss(0.0, math.sqrt(self.wheel_noise_m * abs(rim_r)))
        noisy_l = rim_l + self.rng.gauss(0.0, math.sqrt(self.wheel_noise_m * abs(rim_l)))
        s, a = 0.5 * (noisy_r + noisy_l), (noisy_r - noisy_l) / (2.0 * self.la_m)
        if abs(a) > 1e-12:  # the exact arc
            self.x_m += s / a * (math.sin(self.theta_rad + a) - math.sin(self.theta_rad))
            self.y_m -= s / a * (math.cos(self.theta_rad + a) - math.cos(self.theta_rad))
        else:
            self.x_m += s * math.cos(self.theta_rad)
            self.y_m += s * math.sin(self.theta_rad)
        self.theta_rad += a
        self.t_s += self.dt_s
        self.trail.append((self.t_s, self.x_m, self.y_m, self.theta_rad))
        # The encoders measure angles: nominal rim travel = R dphi = true rim travel / C.
        return (rim_r / self.c_r, rim_l / self.c_l)

    def fix(self, std_xy_m: float = 0.01, lever_arm_m: tuple[float, float] = (0.0, 0.0),
            std_theta_rad: float | None = None, offset_m: tuple[float, float] = (0.0, 0.0)) -> PoseFix:
        """A fix of the current true pose (of the point at lever_arm_m), captured now."""
        c, s = math.cos(self.theta_rad), math.sin(self.theta_rad)
        px = self.x_m + lever_arm_m[0] * c - lever_arm_m[1] * s + self.rng.gauss(0.0, std_xy_m) + offset_m[0]
        py = self.y_m + lever_arm_m[0] * s + lever_arm_m[1] * c + self.rng.gauss(0.0, std_xy_m) + offset_m[1]
        theta = None if std_theta_rad is None else self.theta_rad + self.rng.gauss(0.0, std_theta_rad)
        return PoseFix(px, py, theta, self.t_s, std_xy_m, std_theta_rad, "synthetic")


Motion = Callable[[float], tuple[float, float]]


def straight(t_s: float) -> tuple[float, float]:
    return (0.1, 0.0)


def figure8(t_s: float) -> tuple[float, float]:
    """0.1 m/s on circles of 1 m, the turning direction reversing every 63 s (one loop)."""
    return (0.1, 0.1 if (t_s // 62.83) % 2 == 0 else -0.1)


def run(est: Estimator, drive: Drive, duration_s: float, motion: Motion = straight, *,
        fix_every: int = 20, latency_s: float = 0.1, fix: Callable[[Drive], PoseFix] | None = None,
        on_tick: Callable[[Estimator, Drive], None] | None = None) -> list[str]:
    """Drive for duration_s with a fix every fix_every ticks delivered latency_s late; the outcomes."""
    make = fix or (lambda d: d.fix())
    if not len(est.history):
        est.predict(drive.t_s, 0.0, 0.0)
    pending: list[tuple[float, PoseFix]] = []
    outcomes: list[str] = []
    for k in range(round(duration_s / drive.dt_s)):
        u_r, u_l = drive.step(*motion(drive.t_s))
        est.predict(drive.t_s, u_r, u_l)
        if k % fix_every == fix_every - 1:
            pending.append((drive.t_s + latency_s, make(drive)))
        while pending and pending[0][0] <= drive.t_s + 1e-9:
            outcomes.append(est.apply_fix(pending.pop(0)[1]))
        if on_tick is not None:
            on_tick(est, drive)
    return outcomes
