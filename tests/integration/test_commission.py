"""`wmr-drive commission` against the emulated drives in lock-step: on blocks with answers on stdin,
on the floor from the simulated fixes, and the dynamics; the sim truth is `sim.wiring`."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import pytest
import yaml

from wmr_drive.cli import app
from wmr_drive.cli.main import main
from wmr_drive.config import load
from wmr_drive.tools.commission.floor import Pose, pivot_role

REPO = Path(__file__).resolve().parents[2]
FAMILIES = {  # config, extra overrides, how a swapped pair is wired in the simulator
    "odrive-0.5": ("sim.yaml", [], "{right: {node_id: 1}, left: {node_id: 0}}"),
    "odrive-0.6": ("sim.yaml", ['sim.odrive_firmware="0.6"'], "{right: {node_id: 1}, left: {node_id: 0}}"),
    "cia402": ("sim-cia402.yaml", [], "{right: {node_id: 2}, left: {node_id: 1}}"),
    "roboclaw": ("sim-roboclaw.yaml", [], "{right: {channel: M2}, left: {channel: M1}}"),
}


def commission(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, config: str,
               overrides: list[str], *args: str, answers: str = "") -> tuple[int, dict]:  # type: ignore[type-arg]
    monkeypatch.setattr("sys.stdin", io.StringIO(answers))
    sets = [a for o in overrides for a in ("--set", o)]
    code = main(["commission", "--config", str(REPO / "config" / config), *sets, "--json", *args])
    return code, json.loads(capsys.readouterr().out)


def truth_answer(log: Path, drive: str, config: str) -> str:
    """What a person watching would answer for a drive's spin: its pivot on the simulator's truth."""
    rows = list(csv.DictReader(log.open()))
    column = f"{drive}_cmd_rad_s"
    moving = [i for i, r in enumerate(rows) if abs(float(r[column])) > 1e-6 and r["state"] == "TELEOP"]
    spin = [i for i in moving if i <= moving[0] + 300]  # this drive's first spin (2 s plus the ramp)
    pose = [Pose(float(rows[i]["true_x_m"]), float(rows[i]["true_y_m"]), float(rows[i]["true_theta_rad"]))
            for i in (spin[0] - 1, min(spin[-1] + 60, len(rows) - 1))]
    half_track_m = load(str(REPO / "config" / config)).robot.track_half_width_m
    role, finding = pivot_role(drive, pose[0], pose[1], 0.1, half_track_m)  # type: ignore[arg-type]
    assert finding is None and role is not None
    return f"{role.wheel} {'forward' if role.sign > 0 else 'backward'}"


@pytest.mark.parametrize("family", FAMILIES)
def test_blocks_find_a_reversed_right_wheel(family: str, capsys: pytest.CaptureFixture[str],
                                             monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    config, extra, _ = FAMILIES[family]
    log = tmp_path / "session.csv"
    truth = [*extra, "sim.wiring.right.direction=-1"]
    code, out = commission(capsys, monkeypatch, config, truth, "--no-dynamics", "--log", str(log),
                           answers="right backward\nleft forward\n")
    assert [truth_answer(log, d, config) for d in ("right", "left")] == ["right backward", "left forward"]
    assert code == 0 and [f["code"] for f in out["findings"]] == ["reversed_wheel"]
    assert out["changes"] == {"drives.right.direction": -1}


@pytest.mark.parametrize("family", FAMILIES)
def test_blocks_find_a_swapped_pair(family: str, capsys: pytest.CaptureFixture[str],
                                    monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    config, extra, wiring = FAMILIES[family]
    log = tmp_path / "session.csv"
    # each wheel keeps its true direction (+1 right, -1 left): the swapped drives turn them backward
    truth = [*extra, f"sim.wiring={wiring}", "sim.wiring.right.direction=1", "sim.wiring.left.direction=-1"]
    answers = [None, None]
    code, out = commission(capsys, monkeypatch, config, truth, "--no-dynamics", "--log", str(log),
                           "--write", str(tmp_path / "fixed.yaml"), "--yes",
                           answers="left backward\nright backward\n")
    answers = [truth_answer(log, d, config) for d in ("right", "left")]
    assert answers == ["left backward", "right backward"]
    assert code == 0 and [f["code"] for f in out["findings"]] == ["swapped_pair"]
    ids = ("channel", "M2", "M1") if family == "roboclaw" else ("node_id", *(
        (2, 1) if family == "cia402" else (1, 0)))
    assert out["changes"] == {f"drives.right.{ids[0]}": ids[1], f"drives.left.{ids[0]}": ids[2]}
    fixed = yaml.safe_load((tmp_path / "fixed.yaml").read_text())
    assert fixed["drives"]["right"][ids[0]] == ids[1] and fixed["drives"]["left"][ids[0]] == ids[2]


def test_blocks_stop_on_a_dead_answer_and_change_nothing(capsys: pytest.CaptureFixture[str],
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    code, out = commission(capsys, monkeypatch, "sim.yaml", [], answers="none\nleft forward\n")
    assert code == 1 and out == {"findings": out["findings"], "changes": {}, "dynamics": {}}
    assert [(f["code"], f["stop"]) for f in out["findings"]] == [("dead_drive", True)]


def test_blocks_end_cleanly_when_stdin_ends(capsys: pytest.CaptureFixture[str],
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("sys.stdin", io.StringIO("right forward\n"))
    code = main(["commission", "--config", str(REPO / "config" / "sim.yaml"), "--no-dynamics"])
    assert code == 2 and "input ended" in capsys.readouterr().err


FIXES = "sim.pose_fixes={rate_hz: 10, sigma_xy_m: 0.002, sigma_theta_rad: 0.002}"
# the drives swapped, the one now on the right wheel reversed, 8 % more gear on the left wheel
FLOOR_WIRING = {
    "odrive-0.5": ("node_id", 1, 0),
    "odrive-0.6": ("node_id", 1, 0),
    "cia402": ("node_id", 2, 1),
    "roboclaw": ("channel", "M2", "M1"),
}


@pytest.mark.parametrize("family", FLOOR_WIRING)
def test_the_floor_finds_swap_reversal_and_gear_and_the_fixed_config_tracks(
        family: str, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    config, extra, _ = FAMILIES[family]
    key, right_id, left_id = FLOOR_WIRING[family]
    wiring = (f"sim.wiring={{right: {{{key}: {right_id}, direction: -1, gear_ratio: 1.0}}, "
              f"left: {{{key}: {left_id}, direction: -1, gear_ratio: 1.08}}}}")
    dynamics = [] if family == "odrive-0.5" else ["--no-dynamics"]  # the dynamics on the floor: once
    fixed, log = tmp_path / "fixed.yaml", tmp_path / "session.csv"
    code, out = commission(capsys, monkeypatch, config, [*extra, wiring, FIXES], "--on-floor", "--yes",
                           "--write", str(fixed), "--log", str(log), *dynamics)
    assert code == 0, out
    assert set(out) == {"findings", "changes", "dynamics"}
    assert set(out["dynamics"]) == (set() if dynamics else {"right", "left"})
    assert sorted(f["code"] for f in out["findings"]) == ["reversed_wheel", "swapped_pair"]
    changes = out["changes"]
    assert changes[f"drives.right.{key}"] == right_id and changes[f"drives.left.{key}"] == left_id
    assert changes["drives.right.direction"] == -1 and "drives.left.direction" not in changes
    assert changes["drives.left.gear_ratio"] == pytest.approx(1.08, rel=0.01)
    assert "drives.right.gear_ratio" not in changes  # within the noise of 1.0
    # the robot never left the 1 m box around its start
    rows = list(csv.DictReader(log.open()))
    assert max(max(abs(float(r["true_x_m"])), abs(float(r["true_y_m"]))) for r in rows) < 0.5
    # every move at most 0.15 m/s at either rim (the config's radius 0.11 m)
    assert max(max(abs(float(r["right_cmd_rad_s"])), abs(float(r["left_cmd_rad_s"]))) for r in rows) * 0.11 <= 0.15
    # the corrected config, same truth, localization off: the paper's 1 m diagonal
    cfg = load(str(fixed), ["localization.enabled=false"])
    track = tmp_path / "diagonal.csv"
    app.simulate(cfg, {"kind": "line", "start": [0, 0], "end": [math.sqrt(0.5), math.sqrt(0.5)], "speed": 0.1},
                 15.0, log_path=str(track))
    rows = list(csv.DictReader(track.open()))
    error_m = max(math.hypot(float(r["x_m"]) - float(r["true_x_m"]), float(r["y_m"]) - float(r["true_y_m"]))
                  for r in rows)
    assert error_m < 0.02
    end = rows[-1]
    assert math.hypot(float(end["true_x_m"]) - math.sqrt(0.5), float(end["true_y_m"]) - math.sqrt(0.5)) < 0.02


@pytest.mark.parametrize("firmware", ["0.5", "0.6"])
def test_bring_up_shows_each_odrive_bus_voltage(firmware: str, capsys: pytest.CaptureFixture[str],
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("sys.stdin", io.StringIO("right forward\nleft forward\n"))
    sets = ["--set", f'sim.odrive_firmware="{firmware}"', "--set", "sim.bus_voltage_v=11.2"]
    assert main(["commission", "--config", str(REPO / "config" / "sim.yaml"), *sets, "--no-dynamics"]) == 0
    captured = capsys.readouterr()
    for wheel in ("right", "left"):
        assert f"{wheel} drive armed: state CLOSED_LOOP_CONTROL, error 0, bus 11.2 V (LOW" in captured.err
        assert f"{wheel} drive: state CLOSED_LOOP_CONTROL, error 0, bus 11.2 V (LOW" in captured.out
