"""The full stack in lock-step: daemon loop, ODrive driver, real CAN frames, emulated ODrives, plant.

Expected figures (ideal actuators, exact encoders, dt = 10 ms), judged on along/cross-track errors over the last
20 % of a run, and the safety behaviour of the daemon under every simulator fault.
"""

from __future__ import annotations

import csv
import math
import struct
import uuid
from pathlib import Path
from typing import Any

import can
import pytest

from wmr_drive.cli.app import simulate
from wmr_drive.config import Config, load
from wmr_drive.core.state_machine import EStop, Reset

REPO = Path(__file__).resolve().parents[2]
SIM_YAML = REPO / "config" / "sim.yaml"
DIAGONAL = {"kind": "line", "start": [0, 0], "end": [10, 10], "speed": 0.1}
IDEAL = ["sim.motor_time_constant_s=0", "sim.encoder_counts_per_rev=0"]
WIDE_LIMITS = ["limits.wheel_speed_rad_s=1000", "limits.wheel_accel_rad_s2=100000",
               "limits.linear_speed_m_s=50", "limits.angular_speed_rad_s=50"]


def config(*overrides: str) -> Config:
    return load(SIM_YAML, list(overrides))


def run_rows(cfg: Config, duration_s: float, tmp_path: Path, trajectory: dict[str, Any] = DIAGONAL,
             **kwargs: Any) -> tuple[dict[str, Any], list[dict[str, float | str]]]:
    log = tmp_path / f"run-{uuid.uuid4().hex[:6]}.csv"
    summary = simulate(cfg, trajectory, duration_s, log_path=str(log), **kwargs)
    with log.open() as fh:
        rows: list[dict[str, float | str]] = []
        for row in csv.DictReader(fh):
            rows.append({k: (v if k == "state" else float(v)) for k, v in row.items()})
    return summary, rows


def steady(rows: list[dict[str, float | str]], column: str) -> float:
    """Mean of a column over the last 20 % of the run."""
    tail = rows[int(len(rows) * 0.8):]
    return sum(float(r[column]) for r in tail) / len(tail)


def steady_max_abs(rows: list[dict[str, float | str]], column: str) -> float:
    tail = rows[int(len(rows) * 0.8):]
    return max(abs(float(r[column])) for r in tail)


# ------------------------------------------------------------------------ docs/controllers.md §8 through the stack
def test_odometry_matches_truth_within_2_mm_after_the_full_diagonal_with_real_encoders(tmp_path: Path) -> None:
    cfg = config("sim.motor_time_constant_s=0.05", "sim.encoder_counts_per_rev=4096", *WIDE_LIMITS)
    summary, rows = run_rows(cfg, 150.0, tmp_path)
    assert summary["state"] == "TRACKING"
    end = rows[-1]
    # 10 m, 10 m: the diagonal's end point, reached and held (trajectory ends at 141.4 s).
    assert math.hypot(float(end["true_x_m"]) - 10.0, float(end["true_y_m"]) - 10.0) < 0.01
    worst = max(math.hypot(float(r["x_m"]) - float(r["true_x_m"]), float(r["y_m"]) - float(r["true_y_m"]))
                for r in rows)
    assert worst < 0.002


@pytest.mark.parametrize("controller", ["conventional", "position_orientation", "proposed", "kanayama"])
def test_every_controller_tracks_the_diagonal_through_the_full_stack(controller: str, tmp_path: Path) -> None:
    start = "sim.start_pose=[0, 0, 0.7853981633974483]"  # aligned start: the paper's set-up for A, B, C
    cfg = config(f"control.controller={controller}", start, *IDEAL, *WIDE_LIMITS)
    summary, rows = run_rows(cfg, 40.0, tmp_path)
    assert summary["fault"] is None
    # Truth stays on the line: cross-track of the truth pose against the line y = x.
    worst_truth_cross = max(abs(float(r["true_y_m"]) - float(r["true_x_m"])) / math.sqrt(2) for r in rows)
    assert worst_truth_cross < 0.005
    assert steady_max_abs(rows, "cross_track_m") < 0.001


def test_position_orientation_lags_along_track_by_v_over_kp(tmp_path: Path) -> None:
    cfg = config("control.controller=position_orientation", "sim.start_pose=[0, 0, 0.7853981633974483]",
                 *IDEAL, *WIDE_LIMITS)
    _, rows = run_rows(cfg, 40.0, tmp_path)
    # v_r / Kp = 0.1 / 20 = 5.0 mm (docs/controllers.md §8), within 3 %.
    assert steady(rows, "along_track_m") == pytest.approx(0.005, rel=0.03)


def test_proposed_started_aligned_lags_25_mm_with_sub_millimetre_cross_track(tmp_path: Path) -> None:
    # The paper's law (docs/controllers.md §6C as printed): no feed-forward, no cross-track term.
    cfg = config("control.controller=proposed", "control.feedforward=false", "control.gains={Kn: 0}",
                 "sim.start_pose=[0, 0, 0.7853981633974483]", *IDEAL, *WIDE_LIMITS)
    _, rows = run_rows(cfg, 40.0, tmp_path)
    # v_r / Kp = 0.1 / 4 = 25 mm (docs/controllers.md §8), within 3 %.
    assert steady(rows, "along_track_m") == pytest.approx(0.025, rel=0.03)
    assert steady_max_abs(rows, "cross_track_m") < 0.001


def test_position_orientation_on_a_ccw_circle_lags_in_heading_by_omega_over_ko(tmp_path: Path) -> None:
    cfg = config("control.controller=position_orientation", *IDEAL, *WIDE_LIMITS)
    circle = {"kind": "circle", "radius": 2.0, "speed": 0.1, "direction": "ccw", "turns": 1}
    _, rows = run_rows(cfg, 60.0, tmp_path, trajectory=circle)
    # omega_r / Ko = (0.1 / 2.0) / 14 = 3.571 mrad (docs/controllers.md §8), within 5 %.
    assert steady(rows, "heading_err_rad") == pytest.approx(0.05 / 14, rel=0.05)


def test_kanayama_recovers_from_a_half_metre_lateral_offset_within_5_s(tmp_path: Path) -> None:
    # Start 0.5 m to the left of the diagonal (perpendicular offset), heading along it.
    off = 0.5 / math.sqrt(2)
    cfg = config("control.controller=kanayama", f"sim.start_pose=[{-off!r}, {off!r}, 0.7853981633974483]", *IDEAL)
    _, rows = run_rows(cfg, 12.0, tmp_path)
    first = next(r for r in rows if r["state"] == "TRACKING")
    assert abs(float(first["cross_track_m"])) == pytest.approx(0.5, abs=0.01)
    after_5_s = [r for r in rows if float(r["t_s"]) >= 5.0]
    assert max(abs(float(r["cross_track_m"])) for r in after_5_s) < 0.005
    assert max(abs(float(r["along_track_m"])) for r in after_5_s) < 0.005


def test_kanayama_holds_steady_errors_under_1_mm_from_an_unaligned_start(tmp_path: Path) -> None:
    cfg = config("control.controller=kanayama", *IDEAL)  # default limits, start heading 0 (45° off)
    _, rows = run_rows(cfg, 40.0, tmp_path)
    assert steady_max_abs(rows, "along_track_m") < 0.001
    assert steady_max_abs(rows, "cross_track_m") < 0.001


@pytest.mark.parametrize("controller", ["conventional", "position_orientation", "proposed"])
def test_feedforward_removes_the_along_track_lag(controller: str, tmp_path: Path) -> None:
    cfg = config(f"control.controller={controller}", "control.feedforward=true",
                 "sim.start_pose=[0, 0, 0.7853981633974483]", *IDEAL, *WIDE_LIMITS)
    _, rows = run_rows(cfg, 40.0, tmp_path)
    assert steady_max_abs(rows, "along_track_m") < 0.001


def test_worn_right_wheel_without_calibration_drives_far_off_while_odometry_sees_a_line(tmp_path: Path) -> None:
    cfg = config("control.controller=kanayama", "sim.right_wheel_radius_m=0.09", *IDEAL)
    _, rows = run_rows(cfg, 150.0, tmp_path)
    end = rows[-1]
    truth_vs_odometry = math.hypot(float(end["x_m"]) - float(end["true_x_m"]),
                                   float(end["y_m"]) - float(end["true_y_m"]))
    assert truth_vs_odometry > 1.0  # metres: encoders cannot see a radius error (docs/controllers.md §6)
    assert steady_max_abs(rows, "cross_track_m") < 0.005  # odometry believes it tracks the line


def test_worn_right_wheel_with_the_radius_multiplier_keeps_truth_within_1_cm(tmp_path: Path) -> None:
    # C1 = 0.09 / 0.11 = 9/11 exactly. (The spec's rounded 0.818 leaves a 2.2e-4 radius error,
    # which drifts by eps * s^2 / (4 l_a) = 35 mm over 14.1 m: see the closing note.)
    cfg = config("control.controller=kanayama", "sim.right_wheel_radius_m=0.09",
                 f"robot.right_radius_multiplier={9 / 11!r}", *IDEAL)
    _, rows = run_rows(cfg, 150.0, tmp_path)
    worst = max(math.hypot(float(r["x_m"]) - float(r["true_x_m"]), float(r["y_m"]) - float(r["true_y_m"]))
                for r in rows)
    assert worst < 0.01


# ------------------------------------------------------------------------ safety under faults
FAULTS = [
    ("silence", ["right"], "right wheel: feedback lost"),
    ("error", ["left"], "left drive: error"),
    ("drop_fraction", 1.0, "feedback lost"),
    ("bus_stopped", True, "feedback lost"),
    ("delay_s", 0.2, "feedback lost"),
    ("corrupt_fraction", 1.0, "feedback lost"),
]


class FaultScenario:
    """Injects a fault at t_fault_s and records what the daemon and the devices did."""

    def __init__(self, name: str, value: Any, t_fault_s: float = 3.0, t_clear_s: float | None = None,
                 mode: str | None = None) -> None:
        self.name, self.value, self.t_fault_s, self.t_clear_s, self.mode = name, value, t_fault_s, t_clear_s, mode
        self.detect_t_s: float | None = None
        self.cmd_at_detect: tuple[float, float] | None = None
        self.axes_after: dict[str, tuple[bool, float]] = {}
        self.reset_future: Any = None
        self.trajectory_future: Any = None
        self.states: list[tuple[float, str]] = []

    def __call__(self, t_s: float, core: Any, robot: Any) -> None:
        self.states.append((t_s, core.state))
        if abs(t_s - self.t_fault_s) < 1e-6:
            if self.mode is not None:
                robot.faults.set("corrupt_mode", self.mode)
            robot.faults.set(self.name, self.value)
        if self.detect_t_s is None and core.state == "FAULT":
            self.detect_t_s = t_s
            s = core.latest_sample()
            self.cmd_at_detect = (s.right_cmd_rad_s, s.left_cmd_rad_s)
        elif self.detect_t_s is not None and not self.axes_after and t_s > self.detect_t_s:
            # One cycle after detection the devices have taken in what the daemon sent.
            self.axes_after = {w: (a.armed, a.vel_setpoint_rev_s) for w, a in robot.axes.items()}
        if self.t_clear_s is not None and abs(t_s - self.t_clear_s) < 1e-6:
            robot.faults.clear()
        if self.t_clear_s is not None and abs(t_s - (self.t_clear_s + 0.5)) < 1e-6:
            self.reset_future = core.submit(Reset())


@pytest.mark.parametrize(("name", "value", "cause"), FAULTS, ids=[f[0] for f in FAULTS])
def test_each_simulator_fault_zeroes_both_wheels_in_the_detecting_cycle_then_idles_the_drives(
    name: str, value: Any, cause: str, tmp_path: Path
) -> None:
    scenario = FaultScenario(name, value)
    summary = simulate(config(*IDEAL), DIAGONAL, 5.0, on_cycle=scenario)
    assert summary["state"] == "FAULT"
    assert cause in summary["fault"]
    assert scenario.detect_t_s is not None
    # Lost feedback: the 50 ms timeout plus one 10 ms cycle. A drive error: it is reported by the
    # next heartbeat (100 ms period), plus one cycle.
    bound_s = 0.111 if name == "error" else 0.061
    assert scenario.detect_t_s - scenario.t_fault_s <= bound_s
    assert scenario.cmd_at_detect == (0.0, 0.0)
    if name in ("silence", "error", "delay_s", "corrupt_fraction"):
        # The bus still carries our frames: both axes are disarmed with a zero setpoint.
        assert scenario.axes_after == {"right": (False, 0.0), "left": (False, 0.0)}


def test_corrupted_length_frames_are_counted_and_end_in_the_fault_path(tmp_path: Path) -> None:
    scenario = FaultScenario("corrupt_fraction", 1.0, mode="length")
    summary = simulate(config(*IDEAL), DIAGONAL, 5.0, on_cycle=scenario)
    assert summary["state"] == "FAULT"
    assert summary["counters"]["bad_frames"] > 0
    assert scenario.cmd_at_detect == (0.0, 0.0)


def test_the_daemon_re_arms_only_on_reset_once_the_fault_is_gone(tmp_path: Path) -> None:
    scenario = FaultScenario("silence", ["right"], t_fault_s=2.0, t_clear_s=3.0)
    summary = simulate(config(*IDEAL), DIAGONAL, 5.0, on_cycle=scenario)
    states = dict(scenario.states)
    assert states[2.5] == "FAULT"
    assert states[3.4] == "FAULT"  # the cause is gone at 3.0 s, but nothing re-arms by itself
    assert scenario.reset_future.result(timeout=0) == {"ok": True, "state": "IDLE"}
    assert summary["state"] == "IDLE"
    assert summary["fault"] is None


def test_reset_while_the_cause_persists_is_refused_naming_it(tmp_path: Path) -> None:
    futures: list[Any] = []

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        if abs(t_s - 1.0) < 1e-6:
            robot.faults.set("silence", ["left"])
        if abs(t_s - 2.0) < 1e-6:
            futures.append(core.submit(Reset()))

    summary = simulate(config(*IDEAL), DIAGONAL, 2.5, on_cycle=on_cycle)
    assert summary["state"] == "FAULT"
    with pytest.raises(Exception, match="cannot reset: left"):
        futures[0].result(timeout=0)


def test_no_command_from_before_a_fault_reaches_a_drive_after_re_arming(tmp_path: Path) -> None:
    seen: list[tuple[float, float, float]] = []
    scenario = FaultScenario("silence", ["right"], t_fault_s=2.0, t_clear_s=2.5)

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        scenario(t_s, core, robot)
        if scenario.detect_t_s is not None and t_s > scenario.detect_t_s:
            seen.append((t_s, robot.axes["right"].vel_setpoint_rev_s, robot.axes["left"].vel_setpoint_rev_s))

    summary = simulate(config(*IDEAL), DIAGONAL, 4.0, on_cycle=on_cycle)
    assert summary["state"] == "IDLE"
    assert seen and all(r == 0.0 and lft == 0.0 for _, r, lft in seen)  # IDLE after reset: standstill


def test_an_axis_that_never_arms_fails_start_up_naming_the_axis_and_its_error() -> None:
    summary = simulate(config(*IDEAL, "sim.faults.error=[right]", "safety.arm_timeout_s=0.5"), DIAGONAL, 3.0)
    failure = summary["startup_failure"]
    assert failure is not None
    assert "right drive: error 0x00000040 (MOTOR_FAILED)" in failure
    assert summary["state"] == "FAULT"


def test_estop_zeroes_now_and_holds_until_reset(tmp_path: Path) -> None:
    replies: dict[str, Any] = {}

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        if abs(t_s - 2.0) < 1e-6:
            replies["estop"] = core.submit(EStop())
        if abs(t_s - 2.02) < 1e-6:
            replies["axes"] = {w: (a.armed, a.vel_setpoint_rev_s) for w, a in robot.axes.items()}
        if abs(t_s - 3.0) < 1e-6:
            replies["state_before_reset"] = core.state
            replies["reset"] = core.submit(Reset())

    summary = simulate(config(*IDEAL), DIAGONAL, 3.5, on_cycle=on_cycle)
    assert replies["estop"].result(timeout=0)["state"] == "ESTOP"
    assert replies["axes"] == {"right": (False, 0.0), "left": (False, 0.0)}
    assert replies["state_before_reset"] == "ESTOP"
    assert replies["reset"].result(timeout=0)["ok"] is True
    assert summary["state"] == "IDLE"


def test_bad_frames_and_foreign_traffic_on_the_bus_are_counted_and_never_stop_tracking(tmp_path: Path) -> None:
    channel = f"wmr-test-{uuid.uuid4().hex}"
    intruder = can.Bus(interface="virtual", channel=channel)
    nan_estimates = struct.pack("<ff", math.nan, 0.0)

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        k = round(t_s * 100)
        if 100 <= k < 300 and k % 10 == 0:
            intruder.send(can.Message(arbitration_id=(0 << 5) | 0x09, data=b"\x01\x02\x03", is_extended_id=False))
            intruder.send(can.Message(arbitration_id=(1 << 5) | 0x09, data=nan_estimates, is_extended_id=False))
            intruder.send(can.Message(arbitration_id=(5 << 5) | 0x09, data=bytes(8), is_extended_id=False))
            intruder.send(can.Message(arbitration_id=0x7FF, data=b"\xff", is_extended_id=False))
            intruder.send(can.Message(arbitration_id=0x1ABCDE, data=bytes(8), is_extended_id=True))

    try:
        summary = simulate(config(*IDEAL), DIAGONAL, 4.0, on_cycle=on_cycle, channel=channel)
    finally:
        intruder.shutdown()
    assert summary["state"] == "TRACKING"
    assert summary["fault"] is None
    counters = summary["counters"]
    assert counters["bad_frames"] == 40  # 20 bursts x (one short frame + one NaN frame)
    assert counters["ignored_frames"] >= 60  # 20 bursts x (node 5, id 0x7FF, extended id)
