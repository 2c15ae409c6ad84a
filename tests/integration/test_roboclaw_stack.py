"""The full stack with a RoboClaw: daemon loop, RoboClaw driver, real packet-serial bytes, emulated controller.

Lock-step (`simulate`): the diagonal to the same ground-truth figures as the ODrive stack
(tests/integration/test_lockstep_stack.py), and the daemon's safety under every serial fault.
Real time: the daemon's I/O thread against the emulated RoboClaw on a pseudo-terminal at 115200
baud, in this process (command rate, port closed and reopened) and as `wmr-drive run`.
"""

from __future__ import annotations

import csv
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from wmr_drive.cli.app import Daemon, simulate
from wmr_drive.config import Config, load
from wmr_drive.core.state_machine import Reset, StartTrajectory

REPO = Path(__file__).resolve().parents[2]
SIM_YAML = REPO / "config" / "sim-roboclaw.yaml"
DIAGONAL = {"kind": "line", "start": [0, 0], "end": [10, 10], "speed": 0.1}
IDEAL = ["sim.motor_time_constant_s=0"]  # the encoders still count whole counts (4096 per turn)
WIDE_LIMITS = ["limits.wheel_speed_rad_s=1000", "limits.wheel_accel_rad_s2=100000",
               "limits.linear_speed_m_s=50", "limits.angular_speed_rad_s=50"]
ALIGNED = "sim.start_pose=[0, 0, 0.7853981633974483]"


def config(*overrides: str) -> Config:
    return load(SIM_YAML, list(overrides))


def run_rows(cfg: Config, duration_s: float, tmp_path: Path,
             **kwargs: Any) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    log = tmp_path / f"run-{uuid.uuid4().hex[:6]}.csv"
    summary = simulate(cfg, DIAGONAL, duration_s, log_path=str(log), **kwargs)
    with log.open() as fh:
        rows = [{k: (v if k == "state" else float(v)) for k, v in row.items()} for row in csv.DictReader(fh)]
    return summary, rows


def tail_max_abs(rows: list[dict[str, Any]], column: str) -> float:
    """Largest |value| over the last 20 % of the run."""
    return max(abs(r[column]) for r in rows[int(len(rows) * 0.8):])


# ------------------------------------------------------------------------ the diagonal, lock-step
def test_odometry_matches_truth_within_2_mm_over_the_full_diagonal_with_whole_encoder_counts(tmp_path: Path) -> None:
    cfg = config("sim.motor_time_constant_s=0.05", *WIDE_LIMITS)
    summary, rows = run_rows(cfg, 150.0, tmp_path)
    assert summary["state"] == "TRACKING" and summary["fault"] is None
    end = rows[-1]
    # the diagonal's end (10 m, 10 m), reached at 141.4 s and held
    assert math.hypot(end["true_x_m"] - 10.0, end["true_y_m"] - 10.0) < 0.01
    worst = max(math.hypot(r["x_m"] - r["true_x_m"], r["y_m"] - r["true_y_m"]) for r in rows)
    assert worst < 0.002
    assert summary["counters"]["serial_crc_errors"] == 0 and summary["counters"]["serial_retries"] == 0


def test_kanayama_holds_steady_errors_under_1_mm_from_an_unaligned_start(tmp_path: Path) -> None:
    _, rows = run_rows(config(*IDEAL), 40.0, tmp_path)  # start heading 0: 45° off the line
    assert tail_max_abs(rows, "along_track_m") < 0.001
    assert tail_max_abs(rows, "cross_track_m") < 0.001


@pytest.mark.parametrize("controller", ["conventional", "position_orientation", "proposed"])
def test_the_paper_controllers_keep_the_truth_on_the_line(controller: str, tmp_path: Path) -> None:
    summary, rows = run_rows(config(f"control.controller={controller}", ALIGNED, *IDEAL, *WIDE_LIMITS), 40.0,
                             tmp_path)
    assert summary["fault"] is None
    worst_truth_cross = max(abs(r["true_y_m"] - r["true_x_m"]) / math.sqrt(2) for r in rows)
    assert worst_truth_cross < 0.005
    assert tail_max_abs(rows, "cross_track_m") < 0.001


def test_position_orientation_lags_along_track_by_v_over_kp(tmp_path: Path) -> None:
    _, rows = run_rows(config("control.controller=position_orientation", ALIGNED, *IDEAL, *WIDE_LIMITS), 40.0,
                       tmp_path)
    tail = rows[int(len(rows) * 0.8):]
    # v_r / Kp = 0.1 / 20 = 5.0 mm (docs/controllers.md §8), within 3 %
    assert sum(r["along_track_m"] for r in tail) / len(tail) == pytest.approx(0.005, rel=0.03)


# ------------------------------------------------------------------------ serial faults, lock-step
class FaultScenario:
    """Injects a fault at t_fault_s (optionally clears it and resets later); records what happened."""

    def __init__(self, name: str, value: Any, *, t_fault_s: float = 3.0, t_clear_s: float | None = None,
                 t_reset_s: float | None = None, mode: str | None = None) -> None:
        self.name, self.value, self.mode = name, value, mode
        self.t_fault_s, self.t_clear_s, self.t_reset_s = t_fault_s, t_clear_s, t_reset_s
        self.detect_t_s: float | None = None
        self.cmd_at_detect: tuple[float, float] | None = None
        self.targets_after: dict[str, int] | None = None
        self.states: list[tuple[float, str]] = []
        self.targets: list[tuple[float, int, int, int]] = []  # t, right, left target counts/s, reopens
        self.reset_future: Any = None

    def __call__(self, t_s: float, core: Any, robot: Any) -> None:
        self.states.append((t_s, core.state))
        reopens = core.status().counters.get("serial_reopens", 0)
        self.targets.append((t_s, robot.wheel_command_counts_s("right"), robot.wheel_command_counts_s("left"),
                             reopens))
        if abs(t_s - self.t_fault_s) < 1e-6:
            if self.mode is not None:
                robot.faults.set("corrupt_mode", self.mode)
            robot.faults.set(self.name, self.value)
        if self.detect_t_s is None and core.state == "FAULT":
            self.detect_t_s = t_s
            s = core.latest_sample()
            self.cmd_at_detect = (s.right_cmd_rad_s, s.left_cmd_rad_s)
        elif self.detect_t_s is not None and self.targets_after is None and t_s > self.detect_t_s + 1e-6:
            # one cycle after detection the controller has taken in what the daemon sent
            self.targets_after = {w: robot.wheel_command_counts_s(w) for w in ("right", "left")}
        if self.t_clear_s is not None and abs(t_s - self.t_clear_s) < 1e-6:
            robot.faults.clear()
        if self.t_reset_s is not None and abs(t_s - self.t_reset_s) < 1e-6:
            self.reset_future = core.submit(Reset())

    def state_at(self, t_s: float) -> str:
        return next(s for t, s in self.states if t >= t_s - 1e-6)


FAULTS = [
    # name, value, cause, detection bound [s]
    ("silence", ["right"], "right wheel: feedback lost", 0.111),  # 100 ms feedback timeout + a cycle
    ("error", ["left"], "left drive: error 0x00000080 (M2_DRIVER_FAULT)", 0.111),  # status read every 100 ms
    ("drop_fraction", 1.0, "feedback lost", 0.111),
    ("delay_s", 0.2, "feedback lost", 0.111),
    ("corrupt_fraction", 1.0, "feedback lost", 0.111),
    ("bus_stopped", True, "link serial roboclaw-sim lost: in-process port: gone", 0.011),  # found gone next cycle
]


@pytest.mark.parametrize(("name", "value", "cause", "bound_s"), FAULTS, ids=[f[0] for f in FAULTS])
def test_each_serial_fault_zeroes_both_wheels_in_the_detecting_cycle(name: str, value: Any, cause: str,
                                                                     bound_s: float) -> None:
    scenario = FaultScenario(name, value)
    summary = simulate(config(*IDEAL), DIAGONAL, 5.0, on_cycle=scenario)
    assert summary["state"] == "FAULT"
    assert cause in summary["fault"]
    assert scenario.detect_t_s is not None and scenario.detect_t_s - scenario.t_fault_s <= bound_s
    assert scenario.cmd_at_detect == (0.0, 0.0)
    if name != "bus_stopped":
        # our packets still reach the controller: it holds zero speed from the next exchange on
        assert scenario.targets_after == {"right": 0, "left": 0}
    else:
        # unreachable: the controller's own serial timeout (0.5 s) stops the motors
        after = [(r, lft) for t, r, lft, _ in scenario.targets if t >= scenario.t_fault_s + 0.51]
        assert after and all(v == (0, 0) for v in after)


def test_short_replies_are_counted_and_end_in_the_fault_path() -> None:
    scenario = FaultScenario("corrupt_fraction", 1.0, mode="length")
    summary = simulate(config(*IDEAL), DIAGONAL, 5.0, on_cycle=scenario)
    assert summary["state"] == "FAULT" and "feedback lost" in summary["fault"]
    assert summary["counters"]["serial_short_replies"] > 0
    assert scenario.cmd_at_detect == (0.0, 0.0)


@pytest.mark.parametrize(("name", "value", "counter"), [
    ("drop_fraction", 0.2, "serial_no_replies"),
    ("corrupt_fraction", 0.2, "serial_crc_errors"),
    ("delay_s", 0.001, None),  # 1 ms late: inside the reply timeout's 2 ms margin
])
def test_occasional_serial_errors_are_retried_and_survived(name: str, value: float, counter: str | None) -> None:
    scenario = FaultScenario(name, value, t_fault_s=1.0)
    summary = simulate(config(*IDEAL), DIAGONAL, 6.0, on_cycle=scenario)
    assert summary["fault"] is None and summary["state"] == "TRACKING"
    if counter is not None:
        c = summary["counters"]
        # 5 s x 100 Hz x ~4.1 transactions per cycle x 20 % = ~400 first attempts lost, each retried
        assert c[counter] > 100 and c["serial_retries"] > 100


@pytest.mark.parametrize("name,value", [("bus_stopped", True), ("error", ["right"]), ("silence", ["left"]),
                                        ("corrupt_fraction", 1.0)])
def test_after_a_serial_fault_clears_the_robot_re_arms_only_on_reset(name: str, value: Any) -> None:
    scenario = FaultScenario(name, value, t_fault_s=3.0, t_clear_s=3.3, t_reset_s=4.0)
    summary = simulate(config(*IDEAL), DIAGONAL, 4.5, on_cycle=scenario)
    assert scenario.detect_t_s is not None
    # cleared at 3.3 s: still FAULT until the reset at 4.0 s
    assert {s for t, s in scenario.states if 3.35 <= t < 4.0} == {"FAULT"}
    assert scenario.reset_future is not None and scenario.reset_future.result(0)["ok"]
    assert summary["state"] == "IDLE" and summary["fault"] is None
    if name == "bus_stopped":
        assert summary["counters"]["serial_reopens"] == 1
        # nothing queued before the loss went out after the reopen: every command until the reset is zero
        reopened = [(t, r, lft) for t, r, lft, n in scenario.targets if n >= 1 and t < 4.0]
        assert reopened and all((r, lft) == (0, 0) for _, r, lft in reopened)


# ------------------------------------------------------------------------ real time over a pty
def wait_until(predicate: Callable[[], bool], timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()


@pytest.mark.realtime
def test_the_realtime_daemon_keeps_100_hz_over_a_pty_at_115200_baud_and_survives_an_unplug(tmp_path: Path) -> None:
    from sim_bus.roboclaw import PtyRoboclawServer, RoboclawSimRobot
    from wmr_drive.backends.roboclaw import sim_params_from
    from wmr_drive.runtime.runners import RealtimeRunner

    link = str(tmp_path / "ttyRoboclaw")
    # a generous feedback timeout: this test is about rate and the fault path, and the machine is shared
    cfg = config(f"drives.right.port={link}", f"drives.left.port={link}", "safety.feedback_timeout_s=0.25")
    switch_interval_s = sys.getswitchinterval()
    sys.setswitchinterval(0.001)  # as run_daemon does: the GIL passes to a woken thread within 1 ms
    server = PtyRoboclawServer(RoboclawSimRobot(sim_params_from(cfg)), link, baudrate=115200).start()
    daemon = runner = None
    try:
        daemon = Daemon(cfg)
        core = daemon.core
        port = daemon.hardware.ports[0]
        core.submit(StartTrajectory(core.validate_trajectory(DIAGONAL)))
        runner = RealtimeRunner(core)
        runner.start()
        assert wait_until(lambda: core.state == "TRACKING", 3.0), core.status()

        robot = server.robot
        n0, t0 = robot.speed_commands(), time.monotonic()
        time.sleep(1.0)
        n1, t1 = robot.speed_commands(), time.monotonic()
        rate_hz = (n1 - n0) / (t1 - t0)
        stats = port.exchange_stats()  # type: ignore[attr-defined]
        print(f"\ncommand rate {rate_hz:.1f} Hz; exchange per cycle mean {stats['mean_s'] * 1e3:.2f} ms, "
              f"max {stats['max_s'] * 1e3:.2f} ms over {stats['count']:.0f} cycles; counters {port.counters()}")
        # One 37 packet per 10 ms cycle; a packet whose ACK came late is re-sent within the cycle's
        # budget, so a loaded machine counts more (a catch-up burst after a stall would be far above).
        assert 80.0 <= rate_hz <= 160.0, rate_hz
        assert core.state == "TRACKING", core.fault
        assert stats["mean_s"] < 0.009  # inside the 9 ms budget on average

        robot.faults.bus_stopped = True  # the adapter is unplugged: the pty closes, its link goes away
        assert wait_until(lambda: core.state == "FAULT", 1.0)
        assert (core.fault or "").startswith(f"link serial roboclaw {link} lost: "), core.fault
        assert core.status().link in ("lost", "reconnecting")
        time.sleep(0.3)
        robot.faults.bus_stopped = False  # plugged back in: a new pty linked at the same path
        assert wait_until(lambda: port.counters()["serial_reopens"] >= 1, 2.0)
        assert wait_until(lambda: core.status().link == "connected", 1.0), core.status().links
        time.sleep(0.3)
        assert core.state == "FAULT"  # reopened, fresh feedback again, but no re-arm without reset
        assert robot.wheel_command_counts_s("right") == 0 and robot.wheel_command_counts_s("left") == 0
        reply = core.submit(Reset()).result(3.0)
        assert reply["ok"] and core.state == "IDLE"
        core.submit(StartTrajectory(core.validate_trajectory(DIAGONAL))).result(1.0)
        assert wait_until(lambda: robot.wheel_command_counts_s("right") != 0, 2.0)  # it drives again
        assert core.state == "TRACKING" and core.status().links[0]["losses"] == 1
    finally:
        if daemon is not None:
            daemon.core.request_shutdown()
            daemon.core.stopped.wait(1.0)
            if runner is not None:
                runner.join(2.0)
            daemon.close()
        server.stop()
        sys.setswitchinterval(switch_interval_s)
    assert server.error is None
    assert robot.wheel_command_counts_s("right") == 0  # shutdown commanded zero


@pytest.mark.realtime
def test_wmr_drive_run_with_the_embedded_pty_simulator_arms_and_commands_at_100_hz() -> None:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "wmr_drive.cli", "run", "--config", str(SIM_YAML),
                             "--no-telemetry"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            cwd=REPO, env=env)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")), daemon=True)  # type: ignore[union-attr]
    reader.start()
    try:
        assert wait_until(lambda: any("drives armed: READY" in ln for ln in lines), 10.0), "".join(lines)
        time.sleep(3.0)
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            code = proc.wait(10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            code = proc.wait(5.0)
        reader.join(5.0)
    out = "".join(lines)
    assert code == 0, out
    m = re.search(r"roboclaw sim: (\d+) speed commands received in ([\d.]+) s of serving, ([\d.]+) Hz", out)
    assert m is not None, out
    print(f"\nwmr-drive run: {m.group(0)}")
    # one speed packet per 10 ms cycle from the daemon's first cycle to its last (generous bounds)
    # (retries within the cycle budget re-send a packet whose ACK was late: see the test above)
    assert int(m.group(1)) > 250 and 80.0 <= float(m.group(3)) <= 160.0
