"""`wmr-drive calibrate umbmark`: odometry calibration without fixes, the sequence of runs and its report.

docs/calibration.md §3.2. The robot drives on its own odometry (the fused pose off), each run
from the same mark with heading +x; after each run the true end position in the start frame is
measured (a tape measure, or ground truth in the simulator):

0. baseline (optional): one UMBmark pass with the starting parameters, for Borenstein's E_max before;
1. straight runs: `straight_runs` x `distance_m` straight -> C_r, C_l (scale and ratio, exact arcs;
   from the second pass on l_a is scaled with them, so the turns UMBmark calibrated stay calibrated);
2. a UMBmark pass: `runs` CW and `runs` CCW squares of side `side_m` -> alpha, beta -> C_r, C_l, l_a:
   this pass's estimate of the parameters;
3. steps 1-2 again from the mean of the passes' estimates, until |alpha| and |beta| are below
   `threshold_rad` or twice their 1-sigma from the run-to-run scatter, whichever is larger, after
   at least `min_passes`; or `max_passes` passes. The result is the mean of the estimates of the
   passes whose |alpha| and |beta| were below `linear_rad` (1 deg: the formulas' second-order
   error is then below 0.02 %); the last pass's estimate if none was.

Departures from the starting design (2 m straight runs, then Borenstein's UMBmark on 2 m
squares, repeated until |alpha|, |beta| < 0.1 deg, typically 2 passes), both against the noise:
its fixed 0.1 deg is below the scatter that slip noise of 5 mm per metre leaves on 5 + 5 squares
of 2 m (about 0.15 deg), so on its own every calibration would run all passes; and once the
straight runs have removed the large errors (exactly: they are arcs of any size), every pass is
in UMBmark's linear range and measures the parameters afresh with independent noise, so the
passes are averaged rather than the last one kept (with 2-3 passes the noise of the result drops
by 1.4-1.7x). A pass that still saw large errors (a track 3 % off: alpha 2.7 deg) is left out of
the mean: its estimate carries the linearisation's error (0.05 % of l_a there), which the next
pass no longer has.

A `Runner` drives one run with a given odometry and says where odometry and (in simulation) the
truth ended; a `Measurer` turns a run into the measured true end.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

from wmr_drive.tools.calibrate.umbmark_formulas import (
    Odometry,
    Point,
    StraightResult,
    UmbmarkResult,
    mean_odometry,
    return_error,
    square_points,
    straight_correction,
    umbmark_correction,
)


@dataclass(frozen=True, slots=True)
class RunEnd:
    """Where a run ended, in the start frame [m]: the odometry's belief, and the truth when known."""

    odometry: Point
    truth: Point | None = None


class Runner(Protocol):
    def drive(self, trajectory: Mapping[str, Any], odometry: Odometry, label: str) -> RunEnd:
        """From the mark (heading +x, odometry reset to the origin), drive `trajectory` with `odometry`."""
        ...


class Measurer(Protocol):
    def measure(self, label: str, end: RunEnd) -> Point:
        """The measured true end position (x_m, y_m) of the run `label` in the start frame."""
        ...


@dataclass(frozen=True, slots=True)
class UmbmarkOptions:
    # The defaults come from a Monte-Carlo of this procedure on an exact kinematic robot with slip
    # noise of 5 mm per metre (docs/calibration.md, UMBmark in the project): the turn error alpha
    # is an angle whatever L while its noise grows as sqrt(L), and the straight runs' scale noise
    # falls as 1/sqrt(D); 1.5 m squares, 4 m runs and 3 passes left l_a at 0.13 % RMS against
    # 0.18 % for the starting design's 2 m / 2 m / 2 passes.
    side_m: float = 1.5
    distance_m: float = 4.0
    speed_m_s: float = 0.3
    runs: int = 5  # per direction
    straight_runs: int = 3
    max_passes: int = 3
    threshold_rad: float = math.radians(0.1)
    baseline: bool = True
    min_passes: int = 3
    linear_rad: float = math.radians(1.0)
    verify: bool = False  # one more UMBmark pass with the result, for E_max after (2 x runs more runs)


@dataclass
class UmbmarkReport:
    """Every pass, the parameters before and after, E_max before and after [m]."""

    start: Odometry
    result: Odometry | None = None
    baseline: UmbmarkResult | None = None
    passes: list[tuple[StraightResult, UmbmarkResult]] = field(default_factory=list)
    converged: bool = False
    averaged: int = 0  # passes in the mean (0: the last pass's estimate)
    verification: UmbmarkResult | None = None  # the squares driven with the result (opts.verify)

    @property
    def e_max_before_m(self) -> float | None:
        """The baseline's E_max (the starting parameters), else pass 1's (after its straight runs)."""
        if self.baseline is not None:
            return self.baseline.e_max_m
        return self.passes[0][1].e_max_m if self.passes else None

    @property
    def e_max_after_m(self) -> float | None:
        """The verification pass's E_max (the result's parameters), else the last pass's; see
        `e_max_after_odometry` for the parameters it was measured with."""
        if self.verification is not None:
            return self.verification.e_max_m
        return self.passes[-1][1].e_max_m if self.passes else None

    @property
    def e_max_after_odometry(self) -> Odometry | None:
        """The parameters the squares of E_max after drove with: the result after a verification
        pass; without one, the last pass's (its straight runs' correction), not the result."""
        if self.verification is not None:
            return self.result
        return self.passes[-1][0].corrected if self.passes else None


def _straight(runner: Runner, measurer: Measurer, odometry: Odometry, opts: UmbmarkOptions,
              pass_no: int) -> StraightResult:
    """Straight runs on `odometry`; from pass 2 on l_a keeps the turn ratio the squares calibrated."""
    ends: list[Point] = []
    distances: list[float] = []
    spec = {"kind": "line", "start": [0.0, 0.0], "end": [opts.distance_m, 0.0], "speed": opts.speed_m_s}
    for i in range(opts.straight_runs):
        label = f"pass {pass_no} straight {i + 1}/{opts.straight_runs}"
        end = runner.drive(spec, odometry, label)
        ends.append(measurer.measure(label, end))
        distances.append(math.hypot(*end.odometry))  # the distance odometry believes it drove
    return straight_correction(ends, sum(distances) / len(distances), odometry, keep_turn=pass_no > 1)


def _squares(runner: Runner, measurer: Measurer, odometry: Odometry, opts: UmbmarkOptions, name: str) -> UmbmarkResult:
    errors: dict[str, list[Point]] = {"cw": [], "ccw": []}
    for direction in ("cw", "ccw"):
        spec = {"kind": "waypoints", "points": [list(p) for p in square_points(opts.side_m, direction)],
                "speed": opts.speed_m_s}
        for i in range(opts.runs):
            label = f"{name} {direction.upper()} {i + 1}/{opts.runs}"
            end = runner.drive(spec, odometry, label)
            errors[direction].append(return_error(measurer.measure(label, end), end.odometry))
    return umbmark_correction(errors["cw"], errors["ccw"], opts.side_m, odometry)


def _below_noise(result: UmbmarkResult, threshold_rad: float) -> bool:
    """|alpha| and |beta| below the threshold or twice their 1-sigma (nan: one run, the threshold only)."""
    def limit(sigma: float) -> float:
        return max(threshold_rad, 2.0 * sigma) if math.isfinite(sigma) else threshold_rad

    return abs(result.alpha_rad) < limit(result.alpha_sigma_rad) and abs(result.beta_rad) < limit(result.beta_sigma_rad)


def run_umbmark(runner: Runner, measurer: Measurer, start: Odometry, opts: UmbmarkOptions,
                progress: Callable[[str], None] | None = None) -> UmbmarkReport:
    """The whole sequence (module docstring) from the `start` parameters."""
    say = progress or (lambda _text: None)
    report = UmbmarkReport(start=start)
    odometry = start
    if opts.baseline:
        report.baseline = _squares(runner, measurer, odometry, opts, "baseline")
        say(f"baseline: E_max {report.baseline.e_max_m:.3f} m")
    estimates: list[Odometry] = []
    for n in range(1, opts.max_passes + 1):
        straight = _straight(runner, measurer, odometry, opts, n)
        say(f"pass {n} straight: E_r {straight.right_scale:.5f}, E_l {straight.left_scale:.5f}")
        squares = _squares(runner, measurer, straight.corrected, opts, f"pass {n}")
        if max(abs(squares.alpha_rad), abs(squares.beta_rad)) < opts.linear_rad:
            estimates.append(squares.corrected)
        odometry = mean_odometry(estimates) if estimates else squares.corrected
        report.passes.append((straight, squares))
        small = _below_noise(squares, opts.threshold_rad)
        done = small and n >= opts.min_passes
        say(f"pass {n} UMBmark: alpha {math.degrees(squares.alpha_rad):+.3f} deg, beta "
            f"{math.degrees(squares.beta_rad):+.3f} deg (+-{math.degrees(squares.alpha_sigma_rad):.3f}), "
            f"E_max {squares.e_max_m:.3f} m" + (" (below the threshold and the noise: done)" if done else ""))
        if done:
            report.converged = True
            break
    report.result = odometry
    report.averaged = len(estimates)
    if opts.verify:
        report.verification = _squares(runner, measurer, odometry, opts, "verify")
        say(f"verify: E_max {report.verification.e_max_m:.3f} m with the result")
    return report


def format_report(report: UmbmarkReport, truth: Odometry | None = None) -> str:
    """The operator's summary: each pass, the parameters, E_max before/after, the config snippet."""
    lines = ["UMBmark calibration (docs/calibration.md §3.2)"]
    if report.baseline is not None:
        lines.append(f"  baseline with the starting parameters: E_max {report.baseline.e_max_m:.4f} m")
    for n, (straight, squares) in enumerate(report.passes, 1):
        ax, ay = (math.degrees(a) for a in squares.alpha_xy_rad)
        bx, by = (math.degrees(b) for b in squares.beta_xy_rad)
        lines.append(f"  pass {n}: straight E_r {straight.right_scale:.5f} E_l {straight.left_scale:.5f}; "
                     f"alpha {ax:+.3f}/{ay:+.3f} deg, beta {bx:+.3f}/{by:+.3f} deg (x/y-based, "
                     f"+-{math.degrees(squares.alpha_sigma_rad):.3f}), E_max {squares.e_max_m:.4f} m")
    lines.extend(_e_max_lines(report))
    if not report.converged:
        lines.append("  the last pass's alpha or beta is still above its noise: another pass (--passes) may help; "
                     "check for slip and measuring errors")
    result = report.result or report.start
    names = ("right_radius_multiplier", "left_radius_multiplier", "track_half_width_m")
    values = (result.right_radius_multiplier, result.left_radius_multiplier, result.track_half_width_m)
    starts = (report.start.right_radius_multiplier, report.start.left_radius_multiplier,
              report.start.track_half_width_m)
    for i, (name, value, was) in enumerate(zip(names, values, starts, strict=True)):
        extra = ""
        if truth is not None:
            extra = f"  (truth {truth_value(truth, i):.6f}, error {100.0 * result.relative_to(truth)[i]:+.3f} %)"
        lines.append(f"  {name}: {was:.6f} -> {value:.6f}{extra}")
    lines.append(f"  the result is the mean of {report.averaged} passes' estimates (those with |alpha|, |beta| < 1 deg)"
                 if report.averaged else "  the result is the last pass's estimate (every pass saw errors > 1 deg)")
    lines.append("robot:  # paste into the robot config")
    lines.extend(f"  {name}: {value:.6f}" for name, value in zip(names, values, strict=True))
    return "\n".join(lines)


def _e_max_lines(report: UmbmarkReport) -> list[str]:
    """Borenstein's E_max before and after, each saying which parameters its squares drove with."""
    before, after, used = report.e_max_before_m, report.e_max_after_m, report.e_max_after_odometry
    if before is None or after is None or used is None:
        return []
    how = "the starting parameters" if report.baseline is not None else "pass 1, after its straight runs"
    lines = [f"  Borenstein's E_max before: {before:.4f} m ({how})"]
    if report.verification is not None:
        lines.append(f"  Borenstein's E_max after: {after:.4f} m (verification pass with the result below)")
        return lines
    lines.append(f"  Borenstein's E_max after: {after:.4f} m, measured in pass {len(report.passes)}'s squares with "
                 f"C_r {used.right_radius_multiplier:.6f}, C_l {used.left_radius_multiplier:.6f}, "
                 f"l_a {used.track_half_width_m:.6f} m: not the result below, which no run has driven "
                 "(--verify drives the squares once more with it)")
    return lines


def truth_value(odometry: Odometry, index: int) -> float:
    return (odometry.right_radius_multiplier, odometry.left_radius_multiplier, odometry.track_half_width_m)[index]
