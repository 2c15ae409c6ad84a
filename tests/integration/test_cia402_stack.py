"""The full stack with CiA 402 drives: daemon loop, CiA 402 driver, CANopen frames, emulated drives, plant.

Same figures as the ODrive stack (test_lockstep_stack.py): the paper's diagonal, odometry against
ground truth, steady tracking errors, and the safety behaviour under every simulator fault, plus
the CiA 402 specifics (EMCY, a drive-side FAULT statusword, start-up failure naming node, state
and EMCY code) and a real-time SIGTERM over the socketcand hub.
"""

from __future__ import annotations

import csv
import json
import math
import signal
import struct
import subprocess
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from sim_bus.cia402 import DriveState
from tests.integration.hub_helpers import Frame, Observer, sim_hub_process, start, stop
from wmr_drive.cli.app import simulate
from wmr_drive.config import Config, load
from wmr_drive.core.state_machine import Reset

REPO = Path(__file__).resolve().parents[2]
SIM_YAML = REPO / "config" / "sim-cia402.yaml"
DIAGONAL = {"kind": "line", "start": [0, 0], "end": [10, 10], "speed": 0.1}
IDEAL = ["sim.motor_time_constant_s=0", "sim.encoder_counts_per_rev=0"]
WIDE_LIMITS = ["limits.wheel_speed_rad_s=1000", "limits.wheel_accel_rad_s2=100000",
               "limits.linear_speed_m_s=50", "limits.angular_speed_rad_s=50"]


def config(*overrides: str) -> Config:
    return load(SIM_YAML, list(overrides))


def run_rows(cfg: Config, duration_s: float, tmp_path: Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    log = tmp_path / f"run-{uuid.uuid4().hex[:6]}.csv"
    summary = simulate(cfg, DIAGONAL, duration_s, log_path=str(log))
    with log.open() as fh:
        rows = [{k: (v if k == "state" else float(v)) for k, v in row.items()} for row in csv.DictReader(fh)]
    return summary, rows


def tail_max_abs(rows: list[dict[str, Any]], column: str) -> float:
    """Largest |value| over the last 20 % of the run."""
    return max(abs(r[column]) for r in rows[int(len(rows) * 0.8):])


# ------------------------------------------------------------------------ the diagonal
def test_cia402_drives_track_the_full_diagonal_with_odometry_within_2_mm_of_truth(tmp_path: Path) -> None:
    # Kanayama, as when this was measured: the proposed controller's 45° start-up turn adds
    # ~0.2 mm of SYNC latency error at 1.9 s (a yaw-rate effect, not an odometry drift).
    cfg = config("control.controller=kanayama", "sim.motor_time_constant_s=0.05", "sim.encoder_counts_per_rev=4096",
                 *WIDE_LIMITS)
    summary, rows = run_rows(cfg, 150.0, tmp_path)
    assert summary["state"] == "TRACKING"
    end = rows[-1]
    # The diagonal's end point (10 m, 10 m), reached and held (the trajectory ends at 141.4 s).
    assert math.hypot(end["true_x_m"] - 10.0, end["true_y_m"] - 10.0) < 0.01
    worst = max(math.hypot(r["x_m"] - r["true_x_m"], r["y_m"] - r["true_y_m"]) for r in rows)
    # < 2 mm as with ODrive; here ~1.9 mm: 0.1 m/s x one 10 ms cycle of SYNC -> TPDO latency
    # (1 mm) on top of the 4096-count quantisation the ODrive run also shows (~0.6 mm).
    assert worst < 0.002


def test_kanayama_holds_steady_errors_under_1_mm_with_cia402_drives(tmp_path: Path) -> None:
    _, rows = run_rows(config("control.controller=kanayama", *IDEAL), 40.0, tmp_path)
    assert tail_max_abs(rows, "along_track_m") < 0.001
    assert tail_max_abs(rows, "cross_track_m") < 0.001


def test_profile_velocity_mode_tracks_the_diagonal_as_well() -> None:
    modes: dict[str, int] = {}

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        modes.update({w: a.mode for w, a in robot.axes.items()})

    cfg = config("drives.right.mode=pv", "drives.left.mode=pv", *IDEAL)
    summary = simulate(cfg, DIAGONAL, 40.0, on_cycle=on_cycle)
    assert modes == {"right": 3, "left": 3}  # 0x6060 = 3 profile velocity, written at bring-up
    assert summary["fault"] is None
    assert abs(summary["along_track_m"]) < 0.001 and abs(summary["cross_track_m"]) < 0.001


# ------------------------------------------------------------------------ safety under faults
FAULTS = [
    ("silence", ["right"], "right wheel: feedback lost"),
    ("error", ["left"], "left drive: error 0x00002310 (node 2: EMCY 0x2310 (continuous over current)"),
    ("drop_fraction", 1.0, "feedback lost"),
    ("bus_stopped", True, "feedback lost"),
    ("delay_s", 0.2, "feedback lost"),
    ("corrupt_fraction", 1.0, "feedback lost"),
]


class FaultScenario:
    """Injects a fault (or runs `inject`) at t_fault_s and records what the daemon and the drives did."""

    def __init__(self, name: str = "", value: Any = None, t_fault_s: float = 3.0,
                 inject: Callable[[Any], None] | None = None) -> None:
        self.name, self.value, self.t_fault_s, self.inject = name, value, t_fault_s, inject
        self.detect_t_s: float | None = None
        self.cmd_at_detect: tuple[float, float] | None = None
        self.axes_next_cycle: dict[str, tuple[bool, float]] = {}
        self.axes_later: dict[str, tuple[bool, float]] = {}

    def __call__(self, t_s: float, core: Any, robot: Any) -> None:
        if abs(t_s - self.t_fault_s) < 1e-6:
            if self.inject is not None:
                self.inject(robot)
            else:
                robot.faults.set(self.name, self.value)
        if self.detect_t_s is None and core.state == "FAULT":
            self.detect_t_s = t_s
            s = core.latest_sample()
            self.cmd_at_detect = (s.right_cmd_rad_s, s.left_cmd_rad_s)
        elif self.detect_t_s is not None:
            axes = {w: (a.armed, a.vel_setpoint_rev_s) for w, a in robot.axes.items()}
            if not self.axes_next_cycle:
                self.axes_next_cycle = axes  # the drives have taken in what the daemon sent
            if t_s >= self.detect_t_s + 0.4 - 1e-6 and not self.axes_later:
                self.axes_later = axes


DISABLED = {"right": (False, 0.0), "left": (False, 0.0)}


@pytest.mark.parametrize(("name", "value", "cause"), FAULTS, ids=[f[0] for f in FAULTS])
def test_each_simulator_fault_zeroes_both_wheels_in_the_detecting_cycle_and_disables_both_drives(
    name: str, value: Any, cause: str
) -> None:
    scenario = FaultScenario(name, value)
    summary = simulate(config(*IDEAL), DIAGONAL, 4.0, on_cycle=scenario)
    assert summary["state"] == "FAULT"
    assert cause in summary["fault"]
    assert scenario.detect_t_s is not None
    # Lost feedback: the 50 ms timeout plus one 10 ms cycle; an EMCY arrives within one cycle.
    assert scenario.detect_t_s - scenario.t_fault_s <= (0.011 if name == "error" else 0.061)
    assert scenario.cmd_at_detect == (0.0, 0.0)
    if name in ("drop_fraction", "bus_stopped"):
        # The drives cannot hear the quick stop: their heartbeat consumer (250 ms without the
        # daemon's heartbeat, sent every 50 ms) faults them by themselves, within 0.4 s.
        assert scenario.axes_later == DISABLED
    else:
        # The bus still carries our frames: quick stop + disable voltage act in the next cycle.
        assert scenario.axes_next_cycle == DISABLED
        assert scenario.axes_later == DISABLED


def fault_statusword_without_emcy(robot: Any) -> None:
    """The left drive falls into FAULT and its EMCY is lost (e.g. sent while we were not listening)."""
    drive = robot.axes["left"]
    drive.state = DriveState.FAULT
    drive.demand_counts_s = 0.0


def test_a_drive_side_fault_statusword_without_emcy_takes_the_fault_path() -> None:
    scenario = FaultScenario(inject=fault_statusword_without_emcy)
    summary = simulate(config(*IDEAL), DIAGONAL, 4.0, on_cycle=scenario)
    assert summary["fault"] == ("left drive: error 0x00001000 (node 2: FAULT (statusword 0x0208), "
                                "no EMCY received), state FAULT")
    assert scenario.detect_t_s is not None and scenario.detect_t_s - scenario.t_fault_s <= 0.011
    assert scenario.cmd_at_detect == (0.0, 0.0)
    assert scenario.axes_next_cycle == DISABLED


def test_a_drive_that_never_reaches_operation_enabled_fails_start_up_naming_node_state_and_emcy() -> None:
    summary = simulate(config(*IDEAL, "sim.faults.error=[right]", "safety.arm_timeout_s=0.5"), DIAGONAL, 3.0)
    assert summary["startup_failure"] == (
        "arming timed out after 0.5 s: right drive: error 0x00002310 (node 1: EMCY 0x2310 "
        "(continuous over current), error register 0x03), state FAULT")
    assert summary["state"] == "FAULT"


def test_the_daemon_re_arms_the_drives_only_on_reset_once_the_fault_is_gone() -> None:
    seen: dict[str, Any] = {}

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        k = round(t_s * 100)
        if k == 150:
            robot.faults.set("error", ["left"])
        if k == 200:
            robot.faults.clear()
        if k == 250:
            seen["before_reset"] = (core.state, robot.axes["left"].state_name)
            seen["reset"] = core.submit(Reset())
        if k == 300:
            seen["after"] = {w: a.state_name for w, a in robot.axes.items()}

    summary = simulate(config(*IDEAL), DIAGONAL, 3.5, on_cycle=on_cycle)
    assert seen["before_reset"] == ("FAULT", "FAULT")  # the fault is gone, nothing re-armed by itself
    assert seen["reset"].result(timeout=0) == {"ok": True, "state": "IDLE"}
    assert seen["after"] == {"right": "OPERATION_ENABLED", "left": "OPERATION_ENABLED"}
    assert summary["state"] == "IDLE" and summary["fault"] is None


# ------------------------------------------------------------------------ SIGTERM in real time, over the hub
@pytest.fixture
def sim_hub() -> Iterator[int]:
    with sim_hub_process(SIM_YAML) as port:
        yield port


def rpdo(f: Frame) -> tuple[int, int, int] | None:
    """(node, controlword, target) of an RPDO1 frame, else None."""
    if 0x201 <= f.can_id <= 0x27F and len(f.data) == 6:
        controlword, target = struct.unpack("<Hi", f.data)
        return f.can_id - 0x200, controlword, target
    return None


@pytest.mark.realtime
def test_sigterm_quick_stops_and_disables_both_drives_within_0_2_s_then_exits_0(sim_hub: int) -> None:
    observer = Observer(sim_hub)
    daemon = start(["run", "--config", str(SIM_YAML), "--no-telemetry", "--set", "bus.interface=socketcand",
                    "--set", "bus.host=127.0.0.1", "--set", f"bus.port={sim_hub}", "--set", "bus.channel=can0",
                    "--trajectory", json.dumps(DIAGONAL)])
    try:
        moving = observer.wait_for(lambda f: (r := rpdo(f)) is not None and r[1] == 0x0F and r[2] != 0, 20.0)
        assert moving is not None, "the daemon never drove the wheels"
        time.sleep(0.5)
        t_signal = time.monotonic()
        daemon.send_signal(signal.SIGTERM)
        done = observer.wait_for(lambda f: f.t_s >= t_signal and rpdo(f) == (2, 0x00, 0), 5.0)
        assert done is not None, "no disable voltage after SIGTERM"
        after = [(f.t_s, r) for f in list(observer.frames) if f.t_s >= t_signal and (r := rpdo(f)) is not None]
        for node in (1, 2):
            mine = [(t, cw, target) for t, (n, cw, target) in after if n == node]
            words = [cw for _, cw, _ in mine]
            assert 0x02 in words, f"node {node}: no quick stop after SIGTERM: {words}"
            i = words.index(0x02)
            assert words[i + 1] == 0x00, f"node {node}: quick stop not followed by disable voltage: {words}"
            latency_s = mine[i + 1][0] - t_signal
            assert latency_s < 0.2, f"node {node}: disable voltage {latency_s * 1e3:.0f} ms after SIGTERM"
            assert all(target == 0 for _, _, target in mine[i:])  # no motion after the quick stop
        # The SYNC of that last cycle makes each drive report SWITCH ON DISABLED (statusword & 0x4F == 0x40).
        for node in (1, 2):
            report = observer.wait_for(lambda f, n=node: f.t_s >= t_signal and f.can_id == 0x180 + n
                                       and len(f.data) == 3 and f.data[0] & 0x4F == 0x40, 2.0)
            assert report is not None, f"node {node} never reported SWITCH ON DISABLED after SIGTERM"
        try:
            out, _ = daemon.communicate(timeout=10.0)  # the one SIGTERM above must be enough
        except subprocess.TimeoutExpired:
            out = "did not exit within 10 s of SIGTERM"
        assert daemon.returncode == 0, out
    finally:
        stop(daemon)
        observer.close()


@pytest.mark.realtime
def test_run_with_the_embedded_simulator_arms_cia402_drives_and_stops_on_sigterm() -> None:
    channel = f"wmr-cia402-{uuid.uuid4().hex[:8]}"
    daemon = start(["run", "--config", str(SIM_YAML), "--no-telemetry", "--set", f"bus.channel={channel}",
                    "--trajectory", json.dumps(DIAGONAL)])
    try:
        assert daemon.stdout is not None
        lines: list[str] = []
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:
            line = daemon.stdout.readline()
            if not line:
                break
            lines.append(line)
            if "drives armed: READY" in line:
                break
        assert any("drives armed: READY" in line for line in lines), "".join(lines)
        daemon.send_signal(signal.SIGTERM)
        out, _ = daemon.communicate(timeout=10.0)
        assert daemon.returncode == 0, "".join(lines) + out
        assert "canopen" not in out  # the emulated drives' SDO/PDO chatter stays out of the log
    finally:
        stop(daemon)
