"""`wmr-drive run` with the embedded simulator's `sim.pose_fixes`: JSON on `<prefix>/fix` over Zenoh,
received by the daemon's own subscriber, the path of a real source. Checked from another process."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path
from typing import Any

import pytest
import zenoh

from tests.system.telemetry_helpers import free_port
from wmr_drive.telemetry.session import client_mapping, close_session, open_session

REPO = Path(__file__).resolve().parents[2]
PREFIX = "wmr/sim1"


def _client(port: int, daemon: subprocess.Popen[str], timeout_s: float = 15.0) -> zenoh.Session:
    """A client session to the daemon's endpoint, retried while the daemon starts."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return open_session(client_mapping(f"tcp/127.0.0.1:{port}"), None)
        except Exception:
            if time.monotonic() > deadline or daemon.poll() is not None:
                raise
            time.sleep(0.1)


@pytest.mark.parametrize("config", ["sim.yaml", "sim-roboclaw.yaml"])
def test_the_embedded_simulator_publishes_fixes_the_daemon_fuses(config: str, tmp_path: Path) -> None:
    port = free_port()
    zenoh_cfg = (f'telemetry.zenoh={{mode: peer, listen/endpoints: ["tcp/127.0.0.1:{port}"], '
                 'scouting/multicast/enabled: false}')
    proc = subprocess.Popen(
        [sys.executable, "-m", "wmr_drive.cli", "run", "--config", str(REPO / "config" / config),
         "--set", f"bus.channel=wmr-simfix-{uuid.uuid4().hex[:8]}", "--set", zenoh_cfg,
         "--set", "robot.id=sim1", "--set", "localization.enabled=true",
         "--set", f"localization.state_file={tmp_path / 'calibration.json'}",
         "--set", "sim.pose_fixes={rate_hz: 10, sigma_xy_m: 0.005, latency_s: 0.05}",
         "--set", "telemetry.status_rate_hz=10"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=REPO,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
    )
    fixes: list[dict[str, Any]] = []
    status: list[dict[str, Any]] = []
    lock = threading.Lock()

    def on_fix(sample: zenoh.Sample) -> None:
        with lock:
            fixes.append(json.loads(sample.payload.to_bytes()))

    def on_status(sample: zenoh.Sample) -> None:
        with lock:
            status.append(json.loads(sample.payload.to_bytes()))

    session = None
    try:
        session = _client(port, proc)
        subs = [session.declare_subscriber(f"{PREFIX}/fix", on_fix),
                session.declare_subscriber(f"{PREFIX}/status", on_status)]

        def accepted() -> int:
            with lock:
                loc = status[-1].get("localization") if status else None
            return int(loc["fixes"]["accepted"]) if loc else 0

        deadline = time.monotonic() + 20
        while accepted() < 10 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert accepted() >= 10, status[-1] if status else "no status"
        with lock:
            last, got = status[-1], list(fixes)
        # What a real source sends: the message keys of the issue, capture-stamped in UNIX time.
        assert got and set(got[-1]) == {"x_m", "y_m", "t_capture_s", "std_xy_m", "source"}
        assert abs(time.time() - got[-1]["t_capture_s"]) < 1.0
        assert got[-1]["source"] == "sim" and got[-1]["std_xy_m"] == 0.005
        assert last["localization"]["mode"] == "fused"
        assert last["counters"]["rejected_fixes"] == 0  # present (0) from the start with localization on
        assert status[0]["counters"]["rejected_fixes"] == 0 and "fixes_received" in status[0]["counters"]
        assert last["localization"]["fixes"]["too_old"] == 0  # no start-up artefact (a fix before the first tick)
        for sub in subs:
            sub.undeclare()
    finally:
        if session is not None:
            close_session(session)
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
        try:
            out, _ = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
    assert proc.returncode == 0, out[-3000:]
    assert "simulated pose fixes (sim.pose_fixes) published on wmr/sim1/fix" in out
    # the supervising thread logs the localization's mode changes (runtime/localization_log.py)
    assert "localization: fused (dead_reckoning -> fused): first pose from agreeing fixes" in out, out[-3000:]


def test_the_simulator_in_its_own_process_publishes_fixes_to_the_daemon(tmp_path: Path) -> None:
    # `wmr-drive sim` first: its Zenoh peer keeps retrying the daemon's endpoint until it listens.
    zport, hub_port = free_port(), free_port()
    common = ["--config", str(REPO / "config" / "sim-hub.yaml"), "--set", "robot.id=sim1",
              "--set", f"sim.hub.port={hub_port}", "--set", f"bus.port={hub_port}",
              "--set", f'telemetry.zenoh={{mode: peer, listen/endpoints: ["tcp/127.0.0.1:{zport}"], '
                       'scouting/multicast/enabled: false}']
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    sim = subprocess.Popen([sys.executable, "-m", "wmr_drive.cli", "sim", *common,
                            "--set", "sim.pose_fixes={rate_hz: 10, sigma_xy_m: 0.005, latency_s: 0.05}"],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=REPO, env=env)
    procs = [sim]
    session = None
    try:
        assert sim.stdout is not None
        line = sim.stdout.readline()  # the hub is up once it says where
        assert "socketcand hub on" in line, line
        daemon = subprocess.Popen(
            [sys.executable, "-m", "wmr_drive.cli", "run", *common, "--set", "localization.enabled=true",
             "--set", f"localization.state_file={tmp_path / 'calibration.json'}",
             "--set", "telemetry.status_rate_hz=10"],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=REPO, env=env)
        procs.append(daemon)
        status: list[dict[str, Any]] = []
        session = _client(zport, daemon)
        sub = session.declare_subscriber(f"{PREFIX}/status",
                                         lambda s: status.append(json.loads(s.payload.to_bytes())))
        deadline = time.monotonic() + 25

        def localization() -> dict[str, Any]:
            return dict(status[-1].get("localization") or {}) if status else {}

        while localization().get("fixes", {}).get("accepted", 0) < 10 and time.monotonic() < deadline:
            time.sleep(0.05)
        loc = localization()
        assert loc.get("fixes", {}).get("accepted", 0) >= 10, status[-1] if status else "no status"
        assert loc["mode"] == "fused"
        assert status[-1]["counters"].get("rejected_fixes", 0) == 0
        sub.undeclare()
    finally:
        if session is not None:
            close_session(session)
        outs = []
        for proc in reversed(procs):  # the daemon first, then the simulator it drives
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
            try:
                outs.append(proc.communicate(timeout=10)[0])
            except subprocess.TimeoutExpired:
                proc.kill()
                outs.append(proc.communicate()[0])
    assert all(p.returncode == 0 for p in procs), "\n".join(o[-2000:] for o in outs)
    assert "simulated pose fixes (sim.pose_fixes) published on wmr/sim1/fix toward tcp/127.0.0.1:" in outs[-1]
