"""The experiments of `wmr-drive paper`: controllers, options, robot conditions, as config overrides.

Every run is the full stack (`wmr_drive.cli.app.simulate`) on the paper's line at 0.1 m/s with
ideal actuators and exact encoders (docs/controllers.md §8) and limits opened wide enough never to
bind. The paper's reference jumps to its speed at t = 0: the runs that reproduce it use a
speed profile at 1000 m/s² (full speed after 0.1 ms, inside the first 10 ms period; the
reference position differs from a step by v²/(2a) = 5 µm), the product's default run uses
the shipped 0.5 m/s².
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from wmr_drive.core.kinematics import DiffDriveGeometry

__all__ = [
    "BASE_OVERRIDES",
    "C1_EXACT",
    "C1_PAPER",
    "GROUPS",
    "NOMINAL_RADIUS_M",
    "PAPER_GAINS",
    "SPEED_M_S",
    "TRACK_HALF_WIDTH_M",
    "PaperRun",
    "paper_runs",
]

NOMINAL_RADIUS_M = 0.11  # Table I
TRACK_HALF_WIDTH_M = 0.32  # Table I, l_a
SPEED_M_S = 0.1  # the paper's line speed
WORN_RADIUS_M = 0.09  # the worn wheel
C1_PAPER = 0.818  # the spec's multiplier for it, 9/11 rounded
C1_EXACT = WORN_RADIUS_M / NOMINAL_RADIUS_M  # 9/11 = 0.81818...
STEP_ACCEL_M_S2 = 1000.0  # "a velocity step": full speed within the first control period
SHIPPED_ACCEL_M_S2 = 0.5  # limits.linear_accel_m_s2 of the shipped configs

# What the paper's simulation is: ideal actuators, exact encoders, and (our addition) limits
# opened so the limiter never distorts the paper's controllers. Maxima the schema accepts are
# 1e4 rad/s, 1e6 rad/s², 100 m/s, 100 rad/s, 1000 m/s²; the runs peak at ~206 rad/s, ~2.1e4 rad/s²,
# 0.17 m/s and 70.7 rad/s (conventional, K = 90, first cycles).
BASE_OVERRIDES: tuple[str, ...] = (
    "sim.motor_time_constant_s=0",
    "sim.encoder_counts_per_rev=0",
    "robot.wheel_radius_m=0.11",
    "robot.track_half_width_m=0.32",
    "control.rate_hz=100",
    "limits.wheel_speed_rad_s=1000",
    "limits.wheel_accel_rad_s2=1000000",
    "limits.linear_speed_m_s=10",
    "limits.angular_speed_rad_s=100",
    f"limits.linear_accel_m_s2={STEP_ACCEL_M_S2:g}",
)

PAPER_GAINS: dict[str, dict[str, float]] = {  # Table VI; Kn = 0: the paper has no cross-track term
    "conventional": {"K": 90.0},
    "position_orientation": {"Kp": 20.0, "Ko": 14.0},
    "proposed": {"Kp": 4.0, "Ko": 3.0, "K1": 1.0, "K2": 1.0, "K3": 1.0, "K4": 1.0, "Kn": 0.0},
    "kanayama": {"Kx": 5.0, "Ky": 100.0, "Ktheta": 20.0},  # docs/controllers.md §6K defaults (not in the paper)
}
SHIPPED_PROPOSED = {**PAPER_GAINS["proposed"], "Kn": 0.4}  # the repaired law's defaults

GROUPS = {
    "equal": "equal radii (0.11 m)",
    "worn": "right wheel 0.09 m, C1 = 1",
    "worn_c1": "right wheel 0.09 m, C1 = 0.818",
    "worn_exact": "right wheel 0.09 m, C1 = 9/11",
    "worn_left": "left wheel 0.09 m (the paper's R2), C = 1",
}


@dataclass(frozen=True)
class PaperRun:
    """One experiment: controller, options and robot condition."""

    name: str  # file stem, e.g. "proposed_worn_c1"
    label: str  # table row label
    controller: str
    group: str  # a GROUPS key
    compensator: str = "reference"
    feedforward: bool = False
    start_theta_rad: float = 0.0
    right_true_radius_m: float = NOMINAL_RADIUS_M
    left_true_radius_m: float = NOMINAL_RADIUS_M
    right_multiplier: float = 1.0
    accel_m_s2: float = STEP_ACCEL_M_S2  # the reference's speed profile
    # Expected steady along-track lag [m] and where the expectation comes from (None: none).
    expected_along_m: float | None = None
    expected_source: str = ""
    gains: Mapping[str, float] = field(default_factory=dict)
    paper: str | None = None  # "A", "B" or "C": the paper's controller this run reproduces

    def overrides(self) -> list[str]:
        gains = ", ".join(f"{k}: {v:g}" for k, v in self.gains.items())
        return [
            *BASE_OVERRIDES,
            f"control.controller={self.controller}",
            f"control.gains={{{gains}}}",
            f"control.compensator={self.compensator}",
            f"control.feedforward={'true' if self.feedforward else 'false'}",
            f"sim.start_pose=[0.0, 0.0, {self.start_theta_rad!r}]",
            f"sim.right_wheel_radius_m={self.right_true_radius_m!r}",
            f"sim.left_wheel_radius_m={self.left_true_radius_m!r}",
            f"robot.right_radius_multiplier={self.right_multiplier!r}",
            "robot.left_radius_multiplier=1.0",
        ]

    def believed_geometry(self) -> DiffDriveGeometry:
        """The robot as its odometry and controller see it."""
        return DiffDriveGeometry(NOMINAL_RADIUS_M, TRACK_HALF_WIDTH_M, right_radius_multiplier=self.right_multiplier)

    def true_geometry(self) -> DiffDriveGeometry:
        """The simulated robot as it is."""
        return DiffDriveGeometry(NOMINAL_RADIUS_M, TRACK_HALF_WIDTH_M,
                                 right_radius_multiplier=self.right_true_radius_m / NOMINAL_RADIUS_M,
                                 left_radius_multiplier=self.left_true_radius_m / NOMINAL_RADIUS_M)


def _equal_runs() -> list[PaperRun]:
    g = PAPER_GAINS
    conv_lag = (SPEED_M_S / g["conventional"]["K"], "eq. 9: K e_t = v_r")
    po_lag = (SPEED_M_S / g["position_orientation"]["Kp"], "§8: v_r / Kp")
    prop_lag = (g["proposed"]["K1"] * SPEED_M_S / g["proposed"]["Kp"], "§8: K1 v_r / Kp")
    zero = (0.0, "§8: under 1 mm")
    return [
        PaperRun("conventional", "A conventional (K=90)", "conventional", "equal", gains=g["conventional"],
                 expected_along_m=conv_lag[0], expected_source=conv_lag[1], paper="A"),
        PaperRun("position_orientation", "B position_orientation (Kp=20, Ko=14)", "position_orientation", "equal",
                 gains=g["position_orientation"], expected_along_m=po_lag[0], expected_source=po_lag[1], paper="B"),
        PaperRun("proposed_literal", "C proposed as printed (literal, Kn=0, no ff)", "proposed", "equal",
                 compensator="literal", gains=g["proposed"], expected_source="§6: fails from θ0 = 0", paper="C"),
        PaperRun("proposed_reference", "proposed, reference compensator (Kn=0, no ff)", "proposed", "equal",
                 gains=g["proposed"], expected_along_m=prop_lag[0], expected_source=prop_lag[1]),
        PaperRun("proposed_aligned", "proposed, reference (Kn=0, no ff), start θ0 = π/4", "proposed", "equal",
                 start_theta_rad=math.pi / 4, gains=g["proposed"],
                 expected_along_m=prop_lag[0], expected_source=prop_lag[1]),
        PaperRun("proposed_ff", "proposed, reference + feedforward (Kn=0)", "proposed", "equal", feedforward=True,
                 gains=g["proposed"], expected_along_m=zero[0], expected_source=zero[1]),
        PaperRun("proposed", "proposed as shipped (Kn=0.4, ff)", "proposed", "equal", feedforward=True,
                 gains=SHIPPED_PROPOSED, expected_along_m=zero[0], expected_source=zero[1]),
        PaperRun("proposed_profiled", "proposed as shipped, profiled reference (0.5 m/s²)", "proposed", "equal",
                 feedforward=True, gains=SHIPPED_PROPOSED, accel_m_s2=SHIPPED_ACCEL_M_S2,
                 expected_along_m=zero[0], expected_source=zero[1]),
        PaperRun("kanayama", "kanayama (Kx=5, Ky=100, Kθ=20)", "kanayama", "equal", gains=g["kanayama"],
                 expected_along_m=zero[0], expected_source=zero[1]),
    ]


def paper_runs() -> list[PaperRun]:
    """The experiments, in report order."""
    g = PAPER_GAINS
    runs = _equal_runs()
    by_name = {r.name: r for r in runs}
    for group, c1 in (("worn", 1.0), ("worn_c1", C1_PAPER)):
        for ctrl, base in (("conventional", "conventional"), ("position_orientation", "position_orientation"),
                           ("proposed", "proposed_reference")):
            like = by_name[base]
            runs.append(PaperRun(
                f"{ctrl}_{group}", like.label, ctrl, group, gains=g[ctrl],
                right_true_radius_m=WORN_RADIUS_M, right_multiplier=c1,
                expected_along_m=like.expected_along_m, expected_source=like.expected_source))
    conv = by_name["conventional"]
    runs.append(PaperRun(
        "conventional_worn_exact", conv.label, "conventional", "worn_exact", gains=g["conventional"],
        right_true_radius_m=WORN_RADIUS_M, right_multiplier=C1_EXACT,
        expected_along_m=conv.expected_along_m, expected_source=conv.expected_source))
    # Table V's simulation B: the paper's C with its wheel 2 (here: left) worn to 0.09 m.
    runs.append(PaperRun(
        "proposed_literal_worn_left", by_name["proposed_literal"].label, "proposed", "worn_left",
        compensator="literal", gains=g["proposed"], left_true_radius_m=WORN_RADIUS_M, paper="C"))
    return runs
