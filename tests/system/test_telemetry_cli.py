"""monitor, send and record as child processes against a TelemetryServer + FakeDaemon child."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from wmr_drive.cli.record import COLUMNS

sys.path.insert(0, str(Path(__file__).resolve().parent))
import telemetry_helpers as th


@pytest.fixture(scope="module")
def port() -> Iterator[int]:
    with th.server("--status-rate-hz", "5", prefix="wmr/cli") as (_, p):
        yield p


def conn(port: int) -> list[str]:
    return ["--connect", th.endpoint(port)]


def test_monitor_once_json_prints_every_live_robot_with_pose_errors_and_state(port: int) -> None:
    done = th.run_cli("monitor", *conn(port), "--once", "--json")
    assert done.returncode == 0, done.stderr
    (robot,) = json.loads(done.stdout)["robots"]
    assert (robot["id"], robot["prefix"], robot["alive"]) == ("cli", "wmr/cli", True)
    assert robot["errors"]["along_track_m"] == 0.1  # the fake's constant along-track error
    assert robot["status"]["loop"]["rate_hz"] == 100.0
    assert robot["wheels"]["left"]["cmd_rad_s"] == 1.25


def test_monitor_once_exits_non_zero_when_the_robot_is_absent(port: int) -> None:
    done = th.run_cli("monitor", *conn(port), "--once", "--json", "--robot", "nobody", "--timeout", "0.5")
    assert done.returncode == 1
    assert json.loads(done.stdout) == {"robots": []}


def test_monitor_text_mode_shows_pose_and_state_until_sigint(port: int) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "wmr_drive.cli.monitor", *conn(port), "--interval", "0.2"],
        stdout=subprocess.PIPE, text=True, cwd=th.REPO,
    )
    try:
        time.sleep(1.5)
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=10)
    assert proc.returncode == 0
    last = out.split("\x1b[H\x1b[2J")[-1]
    assert "cli  [alive]  state IDLE" in last
    assert "pose    x" in last and "lateness p99 150 µs" in last


def test_send_prints_the_reply_and_exit_codes_tell_ok_error_and_no_reply(port: int, tmp_path: Path) -> None:
    spec = tmp_path / "line.json"
    spec.write_text('{"kind": "line", "end": [2.0, 0.0], "speed": 0.2}')
    done = th.run_cli("send", *conn(port), "cli", "trajectory", f"@{spec}")
    expected = {"ok": True, "trajectory": {"kind": "line", "progress": 0.0}}
    assert (done.returncode, json.loads(done.stdout)) == (0, expected)
    done = th.run_cli("send", *conn(port), "cli", "pose", "1", "2", "0.5")
    assert (done.returncode, json.loads(done.stdout)) == (0, {"ok": True, "pose": [1.0, 2.0, 0.5]})
    done = th.run_cli("send", *conn(port), "cli", "stop")
    assert done.returncode == 0
    done = th.run_cli("send", *conn(port), "cli", "reset")  # IDLE: the fake refuses
    assert done.returncode == 1
    assert json.loads(done.stdout) == {"ok": False, "error": "nothing to reset: state is IDLE"}
    done = th.run_cli("send", *conn(port), "--timeout", "0.5", "nobody", "stop")
    assert done.returncode == 3
    done = th.run_cli("send", *conn(port), "cli", "trajectory", "{not json")
    assert done.returncode == 2  # caught before anything is sent


def test_send_exits_4_when_nothing_listens() -> None:
    done = th.run_cli("send", "--connect", th.endpoint(th.free_port()), "cli", "stop")
    assert done.returncode == 4


def test_record_writes_the_documented_columns_until_sigint(port: int, tmp_path: Path) -> None:
    out = tmp_path / "run.csv"
    proc = subprocess.Popen(
        [sys.executable, "-m", "wmr_drive.cli.record", *conn(port), "cli", "--out", str(out)],
        stderr=subprocess.PIPE, text=True, cwd=th.REPO,
    )
    try:
        time.sleep(2.0)
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    with out.open(newline="") as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == COLUMNS
    assert rows[0] == ["t_s", "x_m", "y_m", "theta_rad", "x_ref_m", "y_ref_m", "theta_ref_rad", "along_track_m",
                       "cross_track_m", "distance_m", "heading_err_rad", "right_cmd_rad_s", "left_cmd_rad_s",
                       "right_rad_s", "left_rad_s", "state", "v_ref_m_s", "omega_ref_rad_s"]
    data = [dict(zip(rows[0], r, strict=True)) for r in rows[1:]]
    # ~1.5 s of 50 Hz after the subscription is up: well over 10 rows even on a slow machine.
    assert len(data) > 10
    ts = [float(r["t_s"]) for r in data]
    assert ts == sorted(ts)
    last = data[-1]
    # The fake's reference runs 0.1 m ahead along x of the pose; its wheels are fixed values.
    assert float(last["x_ref_m"]) - float(last["x_m"]) == pytest.approx(0.1)
    assert (float(last["right_cmd_rad_s"]), float(last["left_cmd_rad_s"])) == (1.5, 1.25)
    assert (float(last["right_rad_s"]), float(last["left_rad_s"])) == (1.4, 1.2)
    assert float(last["heading_err_rad"]) == 0.01
    assert last["state"] in ("IDLE", "TRACKING", "TELEOP", "ESTOP")
    assert data[-1]["state"] != ""
