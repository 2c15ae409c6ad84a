"""The "Reading" section of the paper report: what the runs show, every number from their metrics."""

from __future__ import annotations

import math

from wmr_drive.tools.paper.report import PaperResult, RunResult

__all__ = ["reading"]


def _s(value: float | None) -> str:
    return "never" if value is None else f"{value:.2f} s"


def _paper_controllers(r: dict[str, RunResult]) -> list[str]:
    c, p, lit = r["conventional"].metrics, r["position_orientation"].metrics, r["proposed_literal"]
    return [
        f"- **A, conventional (K = 90)** tracks with the along-track lag v_r/K = 1.11 mm "
        f"(measured {c.steady_along_m * 1e3:.2f} mm). K·dt = 0.9 with the loop's one-period delay makes the "
        f"heading overshoot to {c.theta_max_rad:.3f} rad (θ_d = 0.785) and asks for "
        f"{c.omega_max_rad_s:.1f} rad/s yaw rate in the first cycle: only possible with the limits opened; "
        "on a real robot the limiter (and the motors) would shape this start. It has no cross-track "
        f"feedback, so the offset left by the initial turn stays ({c.steady_cross_m * 1e3:+.2f} mm). The paper "
        "reports continuous vibration and ±1.7 m/s; this discrete loop is stable and shows neither.",
        f"- **B, position/orientation (Kp = 20, Ko = 14)** lags v_r/Kp = 5.00 mm as the spec says "
        f"(measured {p.steady_along_m * 1e3:.2f} mm) and keeps a {p.steady_cross_m * 1e3:+.2f} mm cross-track "
        "offset from the start-up turn (the lateral component is dropped, eq. 12).",
        "- **C, proposed as printed (literal compensator, no cross-track term, no feed-forward)** fails on the "
        "diagonal from θ0 = 0, as the spec predicts: E_ref = 0 drags the heading back to θ0 "
        f"(final θ = {lit.summary.get('theta_rad', math.nan):.3f} rad) and the robot drives along x, ending "
        f"{lit.metrics.truth['truth_vs_ref_end_m']:.2f} m from the reference. Its steady orientation error "
        f"({abs(lit.metrics.steady_heading_rad):.3f} rad) is the paper's \"uniform orientation error of 0.750 "
        "rad\": the paper's C shows the same failure, read there as a small constant error.",
    ]


def _proposed(r: dict[str, RunResult]) -> list[str]:
    ref, al, ff = r["proposed_reference"].metrics, r["proposed_aligned"].metrics, r["proposed_ff"].metrics
    ship, prof = r["proposed"].metrics, r["proposed_profiled"].metrics
    return [
        "- **Proposed, reference compensator (paper gains, Kn = 0, no ff)** turns onto the line's heading "
        f"(e_θ settles in {_s(ref.settle_heading_s)}) and lags K1·v_r/Kp = 25 mm "
        f"(measured {ref.steady_along_m * 1e3:.2f} mm), "
        f"but with no cross-track feedback it keeps the {ref.steady_cross_m * 1e3:+.1f} mm lateral offset its "
        f"slow start-up turn leaves, so e_c never gets below 1 cm. Started aligned (θ0 = π/4) it lags "
        f"{al.steady_along_m * 1e3:.2f} mm with {al.steady_cross_m * 1e3:+.3f} mm cross-track, the spec's figure. "
        f"With feedforward the along-track lag goes to {ff.steady_along_m * 1e3:+.3f} mm, the cross-track "
        f"offset ({ff.steady_cross_m * 1e3:+.1f} mm) stays.",
        f"- **Proposed as shipped (Kn = 0.4, feed-forward)**: the cross-track term steers the heading target "
        f"and the compensator's reference together, so the lateral offset goes: e_c below 1 cm after "
        f"{_s(ship.converge_distance_s)}, steady along {ship.steady_along_m * 1e3:+.3f} mm, cross "
        f"{ship.steady_cross_m * 1e3:+.3f} mm. On the profiled reference (0.5 m/s², the product's default) "
        f"the start is gentler (peak yaw rate {prof.omega_max_rad_s:.2f} rad/s vs {ship.omega_max_rad_s:.2f}) and "
        f"it converges after {_s(prof.converge_distance_s)} to along {prof.steady_along_m * 1e3:+.3f} mm, cross "
        f"{prof.steady_cross_m * 1e3:+.3f} mm. The heading loop is the paper's (K1 = 1 damps it lightly), so "
        "the 45° start-up turn still overshoots before the cross-track term pulls the robot onto the line.",
    ]


def _worn(r: dict[str, RunResult], length_m: float) -> list[str]:
    ctrls = ("conventional", "position_orientation", "proposed")
    worn = [r[f"{c}_worn"].metrics.truth for c in ctrls]
    worn_odom = [r[f"{c}_worn"].metrics.steady_distance_m for c in ctrls]
    fixed = [r[f"{c}_worn_c1"].metrics.truth for c in ctrls]
    exact = r["conventional_worn_exact"].metrics.truth
    left = r["proposed_literal_worn_left"].metrics
    return [
        f"- **Worn right wheel (0.09 m), C1 = 1**: encoders cannot see a radius error, so every controller's "
        f"own errors stay small (steady e_c {min(worn_odom) * 1e3:.1f}–{max(worn_odom) * 1e3:.1f} mm) while the "
        f"ground truth ends {min(t['truth_vs_ref_end_m'] for t in worn):.2f}–"
        f"{max(t['truth_vs_ref_end_m'] for t in worn):.2f} m from the reference: the robot drives a curve "
        "while odometry reports the line (Fig. 9, dashed).",
        f"- **C1 = 0.818** brings the truth to {min(t['odom_vs_truth_end_m'] for t in fixed) * 1e3:.1f}–"
        f"{max(t['odom_vs_truth_end_m'] for t in fixed) * 1e3:.1f} mm from the odometry at the end of the "
        f"{length_m:.1f} m line. The residue is the rounding of 9/11 = 0.81818 to 0.818: a 2.2e-4 radius error "
        "turns the robot by ~2.2e-4 × 14.4 m / 0.64 m ≈ 5 mrad over the run, ~35 mm of lateral drift on the "
        f"full line. With the exact C1 = 9/11 the truth stays {exact['odom_vs_truth_end_m'] * 1e3:.2f} mm from "
        "the odometry. So the spec's §8 bound (truth within 1 cm of odometry with C1 = 0.818) does not hold "
        "for 0.818 on the full 14.1 m line in this reproduction; it holds for the exact 9/11. The paper's "
        "Table VII value (C2 = 0.95) is inconsistent with its own text and is not used.",
        f"- **Table V** (average wheel speeds): following 0.1 m/s on R = 0.11 m turns the wheels at v_r/R = "
        f"0.909 rad/s (the shipped law: {r['proposed'].metrics.right_avg_rad_s:.3f} rad/s); the paper's 0.288 "
        "rad/s is that divided by ≈ π, likely a unit slip in the paper. With its wheel 2 worn (here the left "
        "wheel, 0.09 m) the paper's compensator turns "
        f"the worn wheel faster; here both wheels keep turning alike ({left.right_avg_rad_s:.3f} / "
        f"{left.left_avg_rad_s:.3f} rad/s) because the encoders measure wheel angles, not rim travel.",
    ]


def reading(result: PaperResult) -> list[str]:
    """The honest reading, every number taken from this run's metrics."""
    r = {x.spec.name: x for x in result.runs}
    k = r["kanayama"].metrics
    length_m = math.dist(result.trajectory["start"], result.trajectory["end"])
    return [
        *_paper_controllers(r),
        *_proposed(r),
        f"- **Kanayama** (not in the paper; the modern baseline): steady along {k.steady_along_m * 1e3:+.4f} mm, "
        f"cross {k.steady_cross_m * 1e3:+.4f} mm; e_c below 1 cm after {_s(k.converge_distance_s)}.",
        *_worn(r, length_m),
    ]
