"""`wmr-drive calibrate fixes`: the guided calibration run with pose fixes (docs/calibration.md §3.1).

The daemon's own estimator (localization on) learns C_r, C_l and l_a while the robot drives an
excitation path: a straight leg (C_r, C_l) along its heading, then figure-8s (both curvatures,
so l_a too), one loop at a time until the sigmas are below the acceptance thresholds (sigma_C <
0.3 %, sigma_l_a < 0.5 % by default) or `max_loops` loops. Accepted when, in addition, the
fixes' NIS per dof is in [0.8, 1.3] (the noise model fits) and no parameter hit a bound.

The run drives a `GuidedSession`: the lock-step simulation (tools/lockstep.LockstepSession) or
the robot in real time with fixes over Zenoh (tools/calibrate/fixes_live.LiveFixSession).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

from wmr_drive.core.samples import CycleSample
from wmr_drive.tools.calibrate.umbmark_formulas import Odometry


class GuidedSession(Protocol):
    """What the guided run needs of a robot with the daemon's estimator on."""

    @property
    def t_s(self) -> float:
        """The session's time [s] (simulated, or since the start)."""
        ...

    @property
    def sample(self) -> CycleSample | None:
        """The latest cycle's sample (the fused pose and the estimator's status)."""
        ...

    def run_for(self, seconds: float) -> None:
        """Let the loop run for `seconds` [s] (the drives armed, the robot still)."""
        ...

    def run_trajectory(self, trajectory: Mapping[str, Any]) -> None:
        """Drive `trajectory` to its end and until the robot is at rest."""
        ...


@dataclass(frozen=True, slots=True)
class GuidedOptions:
    radius_m: float = 1.0
    speed_m_s: float = 0.2
    straight_m: float = 2.0
    max_loops: int = 4
    max_sigma_multiplier: float = 0.003  # sigma of C_r, C_l (fraction) to accept
    max_sigma_track_fraction: float = 0.005  # sigma of l_a / l_a to accept
    nis_band: tuple[float, float] = (0.8, 1.3)


@dataclass
class GuidedReport:
    """The estimator's final status and the verdict; `reasons` says what is still missing."""

    status: Any  # wmr_drive.core.localization.LocalizationStatus
    loops: int
    duration_s: float  # the session's time at the end [s]: simulated, or real on the robot
    accepted: bool = False
    reasons: list[str] = field(default_factory=list)

    @property
    def result(self) -> Odometry:
        s = self.status
        return Odometry(s.right_radius_multiplier, s.left_radius_multiplier, s.track_half_width_m)


def _verdict(status: Any, opts: GuidedOptions) -> list[str]:
    """What keeps the calibration from being accepted (empty: accepted)."""
    reasons = []
    for name, sigma in (("C_r", status.right_radius_multiplier_sigma), ("C_l", status.left_radius_multiplier_sigma)):
        if not sigma < opts.max_sigma_multiplier:
            reasons.append(f"sigma {name} {100 * sigma:.3f} % >= {100 * opts.max_sigma_multiplier:.2f} %")
    track_sigma = status.track_half_width_sigma_m / status.track_half_width_m
    if not track_sigma < opts.max_sigma_track_fraction:
        reasons.append(f"sigma l_a {100 * track_sigma:.3f} % >= {100 * opts.max_sigma_track_fraction:.2f} %")
    nis = status.nis_per_dof_recent
    lo, hi = opts.nis_band
    if not lo <= nis <= hi:
        reasons.append(f"NIS per dof {nis:.2f} outside [{lo}, {hi}]: the fix or wheel noise is mis-stated")
    if status.clamped:
        reasons.append(f"{status.clamped} parameter clamps: a bound was hit (a fault, or a wrong reference)")
    return reasons


def run_guided(session: GuidedSession, opts: GuidedOptions,
               progress: Callable[[str], None] | None = None) -> GuidedReport:
    """The straight leg, then figure-8s until the sigmas are small or max_loops; the verdict."""
    say = progress or (lambda _text: None)
    session.run_for(0.5)  # arm the drives; the first fixes initialise the filter
    sample = session.sample
    assert sample is not None
    x, y, th = sample.x_m, sample.y_m, sample.theta_rad
    leg = {"kind": "line", "end": [x + opts.straight_m * math.cos(th), y + opts.straight_m * math.sin(th)],
           "speed": opts.speed_m_s}
    session.run_trajectory(leg)
    say(f"straight leg {opts.straight_m:g} m done at t = {session.t_s:.1f} s")
    loops = 0
    status = None
    for loops in range(1, opts.max_loops + 1):
        session.run_trajectory({"kind": "figure8", "radius": opts.radius_m, "speed": opts.speed_m_s})
        sample = session.sample
        status = None if sample is None else sample.localization
        if status is None:
            raise RuntimeError("calibrate fixes: the estimator never started (no fix accepted)")
        reasons = _verdict(status, opts)
        say(f"figure-8 {loops}: C_r {status.right_radius_multiplier:.5f} ± {status.right_radius_multiplier_sigma:.5f}, "
            f"C_l {status.left_radius_multiplier:.5f} ± {status.left_radius_multiplier_sigma:.5f}, "
            f"l_a {status.track_half_width_m:.5f} ± {status.track_half_width_sigma_m:.5f} m, "
            f"NIS/dof {status.nis_per_dof_recent:.2f}")
        if not reasons:
            break
    assert status is not None
    report = GuidedReport(status=status, loops=loops, duration_s=session.t_s)
    report.reasons = _verdict(status, opts)
    report.accepted = not report.reasons
    return report


def _sigma_text(i: int, value: float, sigma: float, opts: GuidedOptions | None) -> str:
    """A sigma in its unit and in % as the thresholds are: multipliers' as a fraction, l_a's of l_a."""
    if i < 2:
        pct, limit, unit, of = 100.0 * sigma, None if opts is None else opts.max_sigma_multiplier, "", ""
    else:
        pct, unit, of = 100.0 * sigma / value, " m", " of l_a"
        limit = None if opts is None else opts.max_sigma_track_fraction
    accept = "" if limit is None else f", accepted below {100.0 * limit:.2f} %"
    return f"± {sigma:.6f}{unit} ({pct:.3f} %{of}{accept})"


def format_guided(report: GuidedReport, configured: Odometry, truth: Odometry | None = None,
                  opts: GuidedOptions | None = None) -> str:
    """The result for the operator: each parameter with its sigma in its unit and in % (the unit of
    the acceptance thresholds, printed when `opts` is given), then the `robot:` snippet."""
    s = report.status
    lines = [f"Guided calibration with fixes: straight leg + {report.loops} figure-8 loop(s), "
             f"{report.duration_s:.0f} s, {s.accepted} fixes accepted, {s.rejected} rejected"]
    rows = (("right_radius_multiplier", configured.right_radius_multiplier, s.right_radius_multiplier,
             s.right_radius_multiplier_sigma),
            ("left_radius_multiplier", configured.left_radius_multiplier, s.left_radius_multiplier,
             s.left_radius_multiplier_sigma),
            ("track_half_width_m", configured.track_half_width_m, s.track_half_width_m, s.track_half_width_sigma_m))
    for i, (name, was, value, sigma) in enumerate(rows):
        extra = ""
        if truth is not None:
            extra = f"  (truth {truth_of(truth, i):.6f}, error {100 * (value / truth_of(truth, i) - 1):+.3f} %)"
        lines.append(f"  {name}: configured {was:.6f}, estimated {value:.6f} {_sigma_text(i, value, sigma, opts)}"
                     f"{extra}")
    lines.append(f"  NIS per dof (recent) {s.nis_per_dof_recent:.2f}; clamps {s.clamped}; mode {s.mode}")
    lines.append("  accepted" if report.accepted else "  NOT accepted: " + "; ".join(report.reasons))
    lines.append("robot:  # paste into the robot config (or let the daemon load the state file)")
    lines.extend(f"  {name}: {value:.6f}" for name, _, value, _ in rows)
    return "\n".join(lines)


def truth_of(odometry: Odometry, index: int) -> float:
    return (odometry.right_radius_multiplier, odometry.left_radius_multiplier, odometry.track_half_width_m)[index]
