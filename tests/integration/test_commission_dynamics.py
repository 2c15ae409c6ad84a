"""`wmr-drive commission`'s dynamics steps in lock-step on every drive family: a simulated wheel with
a 0.08 s lag and 0.03 s of dead time is identified within 20 % and 10 ms; the twin it writes, driven
through the same session, gives the measured wheel speeds back within 10 % RMS; the report files."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import pytest
import yaml

from wmr_drive.cli.main import main

REPO = Path(__file__).resolve().parents[2]
FAMILIES = {
    "odrive-0.5": ("sim.yaml", []),
    "odrive-0.6": ("sim.yaml", ['sim.odrive_firmware="0.6"']),
    "cia402": ("sim-cia402.yaml", []),
    "roboclaw": ("sim-roboclaw.yaml", []),
}
TRUTH = ["sim.motor_time_constant_s=0.08", "sim.motor_delay_s=0.03"]
ANSWERS = "right forward\nleft forward\n"


def commission(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, config: str,
               overrides: list[str], *args: str) -> tuple[int, dict]:  # type: ignore[type-arg]
    monkeypatch.setattr("sys.stdin", io.StringIO(ANSWERS))
    sets = [a for o in overrides for a in ("--set", o)]
    code = main(["commission", "--config", config, *sets, "--json", *args])
    return code, json.loads(capsys.readouterr().out)


def wheel_speeds(log: Path, column: str = "{}_rad_s") -> dict[str, list[float]]:
    rows = list(csv.DictReader(log.open()))
    return {w: [float(r[column.format(w)]) for r in rows] for w in ("right", "left")}


def relative_rms(model: list[float], measured: list[float]) -> float:
    assert len(model) == len(measured)
    error = math.sqrt(sum((a - b) ** 2 for a, b in zip(model, measured, strict=True)) / len(measured))
    return error / math.sqrt(sum(b * b for b in measured) / len(measured))


@pytest.mark.parametrize("family", FAMILIES)
def test_dynamics_of_each_wheel_within_bounds(family: str, capsys: pytest.CaptureFixture[str],
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    config, extra = FAMILIES[family]
    code, out = commission(capsys, monkeypatch, str(REPO / "config" / config), [*extra, *TRUTH])
    assert code == 0, out
    assert set(out) == {"findings", "changes", "dynamics"} and out["changes"] == {}
    assert set(out["dynamics"]) == {"right", "left"}
    for wheel, fit in out["dynamics"].items():
        assert set(fit) == {"delay_s", "total_delay_s", "time_constant_s", "gain", "fit_rms_rad_s"}
        assert fit["delay_s"] == pytest.approx(0.03, abs=0.010), (wheel, fit)
        assert fit["time_constant_s"] == pytest.approx(0.08, rel=0.20), (wheel, fit)
        assert fit["gain"] == pytest.approx(1.0, rel=0.05), (wheel, fit)
        assert fit["total_delay_s"] > fit["delay_s"]  # the loop's own latency beside it


def test_the_twin_reproduces_the_measured_wheel_speeds(capsys: pytest.CaptureFixture[str],
                                                       monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    # per-wheel truth, different from what the config believes (a 20 ms lag, no dead time)
    truth = ["sim.right_motor_time_constant_s=0.08", "sim.right_motor_delay_s=0.03",
             "sim.left_motor_time_constant_s=0.12", "sim.left_motor_delay_s=0.05"]
    twin, report, log = tmp_path / "twin.yaml", tmp_path / "report", tmp_path / "session.csv"
    config = str(REPO / "config" / "sim.yaml")
    code, out = commission(capsys, monkeypatch, config, truth, "--twin", str(twin), "--report", str(report),
                           "--log", str(log))
    assert code == 0, out
    assert out["dynamics"]["left"]["delay_s"] == pytest.approx(0.05, abs=0.010)
    assert out["dynamics"]["left"]["time_constant_s"] == pytest.approx(0.12, rel=0.20)
    sim = yaml.safe_load(twin.read_text())["sim"]
    assert "wiring" not in sim
    assert sorted(p.name for p in report.iterdir()) == ["commission.json", "left.png", "right.png", "summary.txt"]
    assert all((report / f"{w}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for w in ("right", "left"))
    assert "dead time" in (report / "summary.txt").read_text()
    # the same session (same answers, same commands) on the twin, and on the config as it believed
    replays = {}
    for name, path in (("twin", str(twin)), ("believed", config)):
        replay_log = tmp_path / f"{name}.csv"
        code, _ = commission(capsys, monkeypatch, path, [], "--log", str(replay_log))
        assert code == 0
        replays[name] = wheel_speeds(replay_log)
        assert wheel_speeds(replay_log, "{}_cmd_rad_s") == wheel_speeds(log, "{}_cmd_rad_s")  # the same commands
    measured = wheel_speeds(log)
    for wheel in ("right", "left"):
        assert relative_rms(replays["twin"][wheel], measured[wheel]) < 0.10, wheel
        assert relative_rms(replays["believed"][wheel], measured[wheel]) > 0.10, wheel  # the check can fail
