"""`wmr-drive commission` ends every stop with zero speed and both drives disabled, on the lock-step
simulator (the emulated ODrive axes' own state is judged): a drive fault in a move, a wheel that does
not move, an encoder whose sign disagrees with its command, an e-stop, Ctrl-C; and every move stays within the
limits and at most 0.15 m/s at the rim."""

from __future__ import annotations

import csv
import io
import itertools
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

import sim_bus.roboclaw.robot as sim_roboclaw_robot
import sim_bus.robot as sim_robot
from wmr_drive.cli.main import main
from wmr_drive.core.state_machine_types import EStop
from wmr_drive.tools.commission import command
from wmr_drive.tools.commission.robot import LockstepRobot

REPO = Path(__file__).resolve().parents[2]
SIM = str(REPO / "config" / "sim.yaml")
RADIUS_M, PERIOD_S = 0.11, 0.01  # config/sim.yaml


def watched(monkeypatch: pytest.MonkeyPatch, during: Callable[[LockstepRobot, str], None] | None = None
            ) -> list[LockstepRobot]:
    """The session's robot, kept for the test; `during(robot, label)` at each wait of a move."""
    robots: list[LockstepRobot] = []

    class Watched(LockstepRobot):
        def __init__(self, cfg: Any) -> None:
            super().__init__(cfg)
            robots.append(self)

        def _wait(self, seconds: float, label: str, each: Callable[[], None] | None = None) -> None:
            if during is not None:
                during(self, label)
            super()._wait(seconds, label, each)

    monkeypatch.setattr(command, "LockstepRobot", Watched)
    return robots


def commission(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, *args: str,
               answers: str = "right forward\nleft forward\n") -> tuple[int, dict]:  # type: ignore[type-arg]
    monkeypatch.setattr("sys.stdin", io.StringIO(answers))
    code = main(["commission", "--config", SIM, "--json", *args])
    out = capsys.readouterr().out
    return code, json.loads(out) if out else {}


def assert_stopped_and_disabled(robot: LockstepRobot, log: Path) -> list[dict[str, str]]:
    """Both emulated drives released (an ODrive axis IDLE, a CiA 402 drive out of OPERATION ENABLED;
    a RoboClaw, which has no idle state in speed mode, holding a zero target), the last command zero."""
    sim = robot.session.robot
    if hasattr(sim, "axes"):
        assert {n: a.armed for n, a in sim.axes.items()} == {"right": False, "left": False}
        assert not any(d["armed"] for d in robot.core.status().drives.values())
    else:
        assert [sim.wheel_command_counts_s(w) for w in ("right", "left")] == [0, 0]
    rows = list(csv.DictReader(log.open()))
    assert float(rows[-1]["right_cmd_rad_s"]) == 0.0 and float(rows[-1]["left_cmd_rad_s"]) == 0.0
    return rows


def test_a_drive_fault_in_a_move_ends_in_zero_and_disabled_drives(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    def fault(robot: LockstepRobot, label: str) -> None:
        if label == "left spin":
            robot.session.robot.faults.error = ["left"]  # the left axis falls into an error, mid-move

    robots = watched(monkeypatch, fault)
    log = tmp_path / "session.csv"
    code, out = commission(capsys, monkeypatch, "--no-dynamics", "--log", str(log))
    assert code == 3 and out["changes"] == {} and out["dynamics"] == {}
    assert [(f["code"], f["stop"]) for f in out["findings"]] == [("aborted", True)]
    assert "left" in out["findings"][0]["text"]
    rows = assert_stopped_and_disabled(robots[0], log)
    assert "FAULT" in {r["state"] for r in rows}


def test_a_wheel_that_does_not_move_stops_the_session_at_once(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    robots = watched(monkeypatch)
    log = tmp_path / "session.csv"
    # the left wheel is held (a brake on, a stalled motor): its speed never leaves zero
    code, out = commission(capsys, monkeypatch, "--set", "sim.left_speed_loss_rad_s=1000", "--log", str(log))
    assert code == 1 and out["changes"] == {} and out["dynamics"] == {}
    assert [(f["code"], f["drive"], f["stop"]) for f in out["findings"]] == [("no_motion", "left", True)]
    rows = assert_stopped_and_disabled(robots[0], log)
    left_moving_s = PERIOD_S * sum(1 for r in rows if float(r["left_cmd_rad_s"]) != 0.0)
    assert 0.5 < left_moving_s < 1.2  # judged from 0.6 s into the 2 s spin, then stopped (the ramp down)


ENCODER_FAMILIES = {
    "odrive-0.5": ("sim.yaml", []),
    "odrive-0.6": ("sim.yaml", ['sim.odrive_firmware="0.6"']),
    "cia402": ("sim-cia402.yaml", []),
    "roboclaw": ("sim-roboclaw.yaml", []),
}


@pytest.mark.parametrize("family", ENCODER_FAMILIES)
def test_an_encoder_against_its_command_is_reported_whatever_the_answer(
        family: str, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    sampler_fn = Callable[..., Callable[[], tuple[float, float]]]

    def flipped(make: sampler_fn) -> sampler_fn:
        def sampler(plant: Any, name: str) -> Callable[[], tuple[float, float]]:
            sample = make(plant, name)
            if name != "right":
                return sample
            return lambda: tuple(-v for v in sample())  # type: ignore[return-value]

        return sampler

    # what the right drive reads of its wheel counts against its motor (a drive-side encoder setting)
    monkeypatch.setattr(sim_robot, "motor_sampler", flipped(sim_robot.motor_sampler))
    monkeypatch.setattr(sim_roboclaw_robot, "angle_sampler", flipped(sim_roboclaw_robot.angle_sampler))
    robots = watched(monkeypatch)
    config, extra = ENCODER_FAMILIES[family]
    log = tmp_path / "session.csv"
    sets = [a for o in extra for a in ("--set", o)]
    monkeypatch.setattr("sys.stdin", io.StringIO("right forward\nleft forward\n"))
    code = main(["commission", "--config", str(REPO / "config" / config), *sets, "--json", "--log", str(log)])
    out = json.loads(capsys.readouterr().out)
    assert code == 1 and out["changes"] == {}
    assert [(f["code"], f["drive"], f["stop"]) for f in out["findings"]] == [("encoder_sign", "right", True)]
    rows = assert_stopped_and_disabled(robots[0], log)
    assert all(float(r["left_cmd_rad_s"]) == 0.0 for r in rows)  # stopped before the left drive's turn


def test_an_e_stop_in_a_move_ends_in_zero_and_disabled_drives(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    def estop(robot: LockstepRobot, label: str) -> None:
        if label == "right steps" and robot.core.state.value == "TELEOP":
            robot.core.submit(EStop())  # as `wmr-drive send <robot> estop` would, mid-step

    robots = watched(monkeypatch, estop)
    log = tmp_path / "session.csv"
    code, out = commission(capsys, monkeypatch, "--log", str(log))
    assert code == 3 and out["changes"] == {} and out["dynamics"] == {}
    assert [(f["code"], f["stop"]) for f in out["findings"]] == [("wiring_ok", False), ("aborted", True)]
    rows = assert_stopped_and_disabled(robots[0], log)
    assert "ESTOP" in {r["state"] for r in rows}


def test_ctrl_c_in_a_move_ends_in_zero_and_disabled_drives(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    moves = []

    def interrupt(robot: LockstepRobot, label: str) -> None:
        moves.append(label)
        if label == "left spin" and moves.count(label) == 1:
            raise KeyboardInterrupt

    robots = watched(monkeypatch, interrupt)
    log = tmp_path / "session.csv"
    code, _ = commission(capsys, monkeypatch, "--log", str(log))
    assert code == 130
    assert_stopped_and_disabled(robots[0], log)


@pytest.mark.parametrize(("limits", "wheel_limit_rad_s", "accel_limit_rad_s2"), [
    ([], 0.15 / RADIUS_M, 100.0),  # the config's limits are wide: 0.15 m/s at the rim binds
    (["limits.wheel_speed_rad_s=0.4", "limits.wheel_accel_rad_s2=4.0"], 0.4, 4.0),  # below the spin's 0.45
])
def test_every_move_stays_within_the_limits(limits: list[str], wheel_limit_rad_s: float, accel_limit_rad_s2: float,
                                            capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
                                            tmp_path: Path) -> None:
    log = tmp_path / "session.csv"
    sets = [a for o in limits for a in ("--set", o)]
    code, out = commission(capsys, monkeypatch, *sets, "--log", str(log))
    assert code == 0 and set(out["dynamics"]) == {"right", "left"}
    rows = list(csv.DictReader(log.open()))
    for wheel in ("right", "left"):
        cmd = [float(r[f"{wheel}_cmd_rad_s"]) for r in rows]
        assert max(abs(c) for c in cmd) <= wheel_limit_rad_s + 1e-9
        assert max(abs(c) for c in cmd) > 0.75 * wheel_limit_rad_s  # the limit is the one that binds
        assert max(abs(b - a) for a, b in itertools.pairwise(cmd)) <= accel_limit_rad_s2 * PERIOD_S + 1e-9
