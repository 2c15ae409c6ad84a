"""`wmr-drive identify` on `simulate` runs of a robot with a 0.08 s motor lag and 0.03 s of dead time.

Per drive family: identify reports each wheel's time constant within 20 % and its dead time
(beyond the loop's own latency) within 10 ms; the twin it writes from a config that believes
other dynamics, simulated with the same trajectory, reproduces the measured wheel speeds within
10 % RMS, which the untouched config does not. The trajectory is a square of waypoints at
0.5 m/s: every corner is a stop, a turn on the spot (the wheels in opposite directions) and a
start, so each wheel sees steps up and down in both directions (ramps of the speed profile).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from wmr_drive.cli.main import main
from wmr_drive.tools.run_metrics import load_run_csv

REPO = Path(__file__).resolve().parents[2]
SQUARE = json.dumps({"kind": "waypoints", "points": [[0, 0], [0.5, 0], [0.5, 0.5], [0, 0.5], [0, 0]], "speed": 0.5})
DURATION_S = "10"
TAU_S, DELAY_S = 0.08, 0.03
FAMILIES = {
    "odrive-0.5": ("sim.yaml", {}),
    "odrive-0.6": ("sim.yaml", {"odrive_firmware": "0.6"}),
    "cia402": ("sim-cia402.yaml", {}),
    "roboclaw": ("sim-roboclaw.yaml", {}),
}
# A second robot whose wheels differ: the left one slower to start and quicker to follow.
LEFT_OWN = {"left_motor_time_constant_s": 0.05, "left_motor_delay_s": 0.047}


def _configs(tmp_path: Path, family: str, truth_extra: dict[str, float] | None = None) -> tuple[Path, Path]:
    """(believed, truth): the family's config with brisk speed profiles; the truth adds the dynamics."""
    name, sim_extra = FAMILIES[family]
    doc: dict[str, Any] = yaml.safe_load((REPO / "config" / name).read_text(encoding="utf-8"))
    doc["limits"]["linear_accel_m_s2"] = 3.0  # steps of the wheel command sharper than the lag
    doc["sim"].update(sim_extra)
    assert doc["sim"].get("motor_time_constant_s", 0.0) != TAU_S and not doc["sim"].get("motor_delay_s")
    believed = tmp_path / "believed.yaml"
    believed.write_text(yaml.safe_dump(doc), encoding="utf-8")
    doc["sim"].update(motor_time_constant_s=TAU_S, motor_delay_s=DELAY_S, **(truth_extra or {}))
    truth = tmp_path / "truth.yaml"
    truth.write_text(yaml.safe_dump(doc), encoding="utf-8")
    return believed, truth


def _simulate(config: Path, log: Path) -> None:
    assert main(["simulate", "--config", str(config), "--trajectory", SQUARE, "--duration", DURATION_S,
                 "--log", str(log)]) == 0


def _relative_rms(twin: Path, measured: Path) -> dict[str, float]:
    a, b = load_run_csv(twin), load_run_csv(measured)
    assert len(a) == len(b)
    out = {}
    for wheel in ("right", "left"):
        y, y_twin = b[f"{wheel}_rad_s"], a[f"{wheel}_rad_s"]
        out[wheel] = float(np.sqrt(np.mean((y_twin - y) ** 2)) / np.sqrt(np.mean(y**2)))
    return out


@pytest.mark.parametrize("family", list(FAMILIES))
def test_identify_finds_lag_and_dead_time_and_its_twin_reproduces_the_wheels(
        tmp_path: Path, family: str, capsys: pytest.CaptureFixture[str]) -> None:
    believed, truth = _configs(tmp_path, family)
    run = tmp_path / "run.csv"
    _simulate(truth, run)
    capsys.readouterr()
    twin = tmp_path / "twin.yaml"
    assert main(["identify", str(run), "--json", "--config", str(believed), "--twin", str(twin)]) == 0
    dynamics = json.loads(capsys.readouterr().out)["dynamics"]
    for wheel in ("right", "left"):
        d = dynamics[wheel]
        assert d["time_constant_s"] == pytest.approx(TAU_S, rel=0.2), wheel
        assert d["delay_s"] == pytest.approx(DELAY_S, abs=0.01), wheel
        assert d["total_delay_s"] > d["delay_s"]  # the loop's own latency on top
        assert d["windows_s"], wheel
    twin_run, believed_run = tmp_path / "twin.csv", tmp_path / "believed.csv"
    _simulate(twin, twin_run)
    _simulate(believed, believed_run)
    twin_error, believed_error = _relative_rms(twin_run, run), _relative_rms(believed_run, run)
    for wheel in ("right", "left"):
        assert twin_error[wheel] < 0.10, (wheel, twin_error)
        assert believed_error[wheel] > 0.10, (wheel, believed_error)  # the check tells a wrong model apart


def test_each_wheel_gets_its_own_dynamics(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    believed, truth = _configs(tmp_path, "odrive-0.5", LEFT_OWN)
    _simulate(truth, tmp_path / "run.csv")
    capsys.readouterr()
    twin = tmp_path / "twin.yaml"
    assert main(["identify", str(tmp_path / "run.csv"), "--json", "--config", str(believed), "--twin", str(twin)]) == 0
    dynamics = json.loads(capsys.readouterr().out)["dynamics"]
    assert dynamics["right"]["time_constant_s"] == pytest.approx(TAU_S, rel=0.2)
    assert dynamics["right"]["delay_s"] == pytest.approx(DELAY_S, abs=0.01)
    assert dynamics["left"]["time_constant_s"] == pytest.approx(0.05, rel=0.2)
    assert dynamics["left"]["delay_s"] == pytest.approx(0.047, abs=0.003)  # a fraction of a period
    _simulate(twin, tmp_path / "twin.csv")
    assert max(_relative_rms(tmp_path / "twin.csv", tmp_path / "run.csv").values()) < 0.10


def test_identify_reads_the_same_run_from_mcap(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("mcap")
    _, truth = _configs(tmp_path, "odrive-0.5")
    _simulate(truth, tmp_path / "run.csv")
    _simulate(truth, tmp_path / "run.mcap")
    capsys.readouterr()
    results = []
    for name in ("run.csv", "run.mcap"):
        assert main(["identify", str(tmp_path / name), "--json", "--config", str(truth)]) == 0
        results.append(json.loads(capsys.readouterr().out)["dynamics"])
    for wheel in ("right", "left"):
        csv_fit, mcap_fit = results[0][wheel], results[1][wheel]
        assert mcap_fit["delay_s"] == pytest.approx(DELAY_S, abs=0.01)
        assert mcap_fit["time_constant_s"] == pytest.approx(csv_fit["time_constant_s"], rel=0.01)
        assert mcap_fit["delay_s"] == pytest.approx(csv_fit["delay_s"], abs=0.001)


def test_identify_a_run_logged_at_half_the_loop_rate(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # What a `record` CSV at the default 50 Hz telemetry rate gives of the 100 Hz loop: every other row.
    believed, truth = _configs(tmp_path, "cia402")
    _simulate(truth, tmp_path / "run.csv")
    lines = (tmp_path / "run.csv").read_text(encoding="utf-8").splitlines()
    half = tmp_path / "half.csv"
    half.write_text("\n".join([lines[0], *lines[1::2]]) + "\n", encoding="utf-8")
    capsys.readouterr()
    assert main(["identify", str(half), "--json", "--config", str(believed)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["period_s"] == pytest.approx(0.02)
    assert out["loop_latency_s"] == pytest.approx(0.02)  # CiA 402: two loop periods, not two rows
    for wheel in ("right", "left"):
        d = out["dynamics"][wheel]
        assert d["time_constant_s"] == pytest.approx(TAU_S, rel=0.2), wheel
        assert d["delay_s"] == pytest.approx(DELAY_S, abs=0.01), wheel
        # The ramped command held over a row looks half a loop period older than it is (docs).
        assert d["delay_s"] == pytest.approx(DELAY_S - 0.005, abs=0.002), wheel
        assert d["total_delay_s"] == pytest.approx(d["delay_s"] + 0.02), wheel
