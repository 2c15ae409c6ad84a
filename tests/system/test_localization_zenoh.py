"""The real daemon (`wmr-drive run`, embedded simulator) with localization on, fed fixes over Zenoh.

A fix source publishes JSON on `wmr/sim1/fix`; the daemon validates and counts each one, the
control thread applies the good ones. Checked from outside: status.localization, pose.source,
odom_raw, cmd/calibration, `wmr-drive send sim1 calibration`, and the state file written on stop.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
import zenoh

from tests.system.telemetry_helpers import free_port
from wmr_drive.telemetry.session import client_mapping, close_session, open_session

REPO = Path(__file__).resolve().parents[2]
PREFIX = "wmr/sim1"


class Rig:
    """The daemon process and a Zenoh client holding the latest sample of each key."""

    def __init__(self, port: int, state_file: Path) -> None:
        self.port = port
        zenoh_cfg = (f'telemetry.zenoh={{mode: peer, listen/endpoints: ["tcp/127.0.0.1:{port}"], '
                     'scouting/multicast/enabled: false}')
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "wmr_drive.cli", "run", "--config", str(REPO / "config" / "sim.yaml"),
             "--set", f"bus.channel=wmr-loc-{uuid.uuid4().hex[:8]}", "--set", zenoh_cfg,
             "--set", "localization.enabled=true", "--set", f"localization.state_file={state_file}",
             "--set", "telemetry.status_rate_hz=10"],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=REPO,
            env=dict(os.environ, PYTHONUNBUFFERED="1"),
        )
        self.latest: dict[str, dict[str, Any]] = {}
        self._lock = threading.Lock()
        self.session: zenoh.Session | None = None
        deadline = time.monotonic() + 15
        while self.session is None:
            try:
                self.session = open_session(client_mapping(f"tcp/127.0.0.1:{port}"), None)
            except Exception:
                if time.monotonic() > deadline or self.proc.poll() is not None:
                    raise
                time.sleep(0.1)
        self._subs = [self.session.declare_subscriber(f"{PREFIX}/{key}", self._on_sample)
                      for key in ("pose", "status", "odom_raw")]

    def _on_sample(self, sample: zenoh.Sample) -> None:
        with self._lock:
            self.latest[str(sample.key_expr).rsplit("/", 1)[-1]] = json.loads(sample.payload.to_bytes())

    def wait(self, key: str, predicate: Any, timeout_s: float = 10.0) -> dict[str, Any]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                value = self.latest.get(key)
            if value is not None and predicate(value):
                return value
            time.sleep(0.02)
        raise AssertionError(f"{key}: condition not met; last {self.latest.get(key)}")

    def put_fix(self, body: dict[str, Any] | bytes) -> None:
        assert self.session is not None
        payload = body if isinstance(body, bytes) else json.dumps(body).encode()
        self.session.put(f"{PREFIX}/fix", payload)

    def query(self, command: str) -> dict[str, Any]:
        assert self.session is not None
        for reply in self.session.get(f"{PREFIX}/cmd/{command}", timeout=5.0):
            sample = reply.ok if reply.ok is not None else reply.err
            return dict(json.loads(sample.payload.to_bytes()))
        raise AssertionError(f"no reply to {command}")

    def stop(self) -> tuple[int, str]:
        if self.session is not None:
            close_session(self.session)
            self.session = None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            out, _ = self.proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, _ = self.proc.communicate()
        return self.proc.returncode, out


@pytest.fixture
def rig(tmp_path: Path) -> Iterator[Rig]:
    daemon = Rig(free_port(), tmp_path / "state" / "calibration.json")
    try:
        daemon.wait("status", lambda s: s["state"] == "IDLE", timeout_s=15)
        yield daemon
    finally:
        daemon.stop()


def test_fixes_over_zenoh_are_validated_counted_fused_and_the_calibration_saved(rig: Rig, tmp_path: Path) -> None:
    status = rig.wait("status", lambda s: s.get("localization") is not None)
    assert status["localization"]["mode"] == "dead_reckoning" and status["localization"]["source"] == "odometry"
    for _ in range(10):  # the robot stands at the origin: fixes there, stamped at capture
        rig.put_fix({"x_m": 0.002, "y_m": -0.001, "t_capture_s": time.time() - 0.05, "std_xy_m": 0.01,
                     "source": "test"})
        time.sleep(0.1)
    rig.put_fix({"x_m": 0.0, "y_m": 0.0})  # no stamp: arrival minus localization.latency_s
    rig.put_fix({"x_m": 0.0, "y_m": 0.0, "colour": "red"})  # unknown field
    rig.put_fix(b'{"x_m": NaN, "y_m": 0}')  # not JSON's numbers
    rig.put_fix({"x_m": 0.0, "y_m": 0.0, "t_capture_s": time.time() + 60.0})  # from the future
    # 11 valid fixes: the first three (they agree) give the first pose, the other 8 are accepted.
    status = rig.wait("status", lambda s: s["counters"].get("rejected_fixes", 0) >= 3
                      and s["localization"]["fixes"]["accepted"] >= 8)
    loc = status["localization"]
    assert status["counters"]["fixes_received"] >= 11 and status["counters"]["rejected_fixes"] == 3
    assert loc["mode"] == "fused" and loc["source"] == "fused" and loc["fixes"]["rejected"] == 0
    assert loc["geometry"]["right_radius_multiplier"]["configured"] == 1.0
    pose = rig.wait("pose", lambda p: p.get("source") == "fused")
    assert abs(pose["x_m"]) < 0.01 and abs(pose["y_m"]) < 0.01
    odom = rig.wait("odom_raw", lambda o: True)
    assert set(odom) == {"t", "seq", "x_m", "y_m", "theta_rad"}
    reply = rig.query("calibration")
    assert reply["ok"] is True and reply["accepted_fixes"] >= 8
    snippet = subprocess.run(
        [sys.executable, "-m", "wmr_drive.cli", "send", "--connect", f"tcp/127.0.0.1:{rig.port}", "sim1",
         "calibration"], capture_output=True, text=True, timeout=30, cwd=REPO, check=False)
    assert snippet.returncode == 0, snippet.stderr
    assert set(yaml.safe_load(snippet.stdout)["robot"]) == {"right_radius_multiplier", "left_radius_multiplier",
                                                           "track_half_width_m"}
    code, out = rig.stop()
    assert code == 0, out
    saved = json.loads((tmp_path / "state" / "calibration.json").read_text())
    assert saved["robot_id"] == "sim1" and saved["accepted_fixes"] >= 8
