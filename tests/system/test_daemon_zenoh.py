"""The real daemon (`wmr-drive run` on the embedded simulator) seen and commanded over Zenoh.

Separate processes on loopback: the daemon listens on a free tcp/127.0.0.1 port with
multicast scouting off; this test is a Zenoh client of it.
"""

from __future__ import annotations

import itertools
import json
import math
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
import zenoh

from tests.system.telemetry_helpers import free_port
from wmr_drive.telemetry.session import client_mapping, close_session, open_session

REPO = Path(__file__).resolve().parents[2]
PREFIX = "wmr/sim1"


class Daemon:
    def __init__(self, port: int, *extra: str) -> None:
        self.port = port
        self.started_s = time.monotonic()
        zenoh_cfg = (f'telemetry.zenoh={{mode: peer, listen/endpoints: ["tcp/127.0.0.1:{port}"], '
                     'scouting/multicast/enabled: false}')
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "wmr_drive.cli", "run", "--config", str(REPO / "config" / "sim.yaml"),
             "--set", f"bus.channel=wmr-zenoh-{uuid.uuid4().hex[:8]}", "--set", zenoh_cfg,
             "--set", "safety.cmd_vel_timeout_s=0.5", *extra],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=REPO,
            env=dict(os.environ, PYTHONUNBUFFERED="1"),
        )

    def stop(self) -> tuple[int, str]:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            out, _ = self.proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, _ = self.proc.communicate()
        return self.proc.returncode, out


class Client:
    """A Zenoh client session with the latest sample of every telemetry key."""

    def __init__(self, port: int) -> None:
        self.session = open_session(client_mapping(f"tcp/127.0.0.1:{port}"), None)
        self.latest: dict[str, dict[str, Any]] = {}
        self.seqs: dict[str, list[int]] = {"pose": [], "errors": [], "wheels": []}
        self.alive_events: list[tuple[float, str]] = []
        self._lock = threading.Lock()
        self._subs = [
            self.session.declare_subscriber(f"{PREFIX}/{key}", self._on_sample) for key in
            ("pose", "errors", "wheels", "status")
        ]
        self._token_sub = self.session.liveliness().declare_subscriber(f"{PREFIX}/alive", self._on_token)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr).rsplit("/", 1)[-1]
        value = json.loads(sample.payload.to_bytes())
        with self._lock:
            self.latest[key] = value
            if key in self.seqs:
                self.seqs[key].append(int(value["seq"]))

    def _on_token(self, sample: zenoh.Sample) -> None:
        self.alive_events.append((time.monotonic(), str(sample.kind)))

    def query(self, command: str, payload: Any = None, raw: bytes | None = None) -> dict[str, Any]:
        body = raw if raw is not None else (json.dumps(payload).encode() if payload is not None else None)
        kwargs: dict[str, Any] = {"timeout": 5.0}
        if body is not None:
            kwargs["payload"] = body
        for reply in self.session.get(f"{PREFIX}/cmd/{command}", **kwargs):
            if reply.ok is not None:
                return dict(json.loads(reply.ok.payload.to_bytes()))
            return dict(json.loads(reply.err.payload.to_bytes()))
        raise AssertionError(f"no reply to {command}")

    def wait_state(self, state: str, timeout_s: float = 5.0) -> dict[str, Any]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            status = self.latest.get("status")
            if status is not None and status["state"] == state:
                return status
            time.sleep(0.02)
        raise AssertionError(f"state {state} not reached; last status {self.latest.get('status')}")

    def close(self) -> None:
        close_session(self.session)


@pytest.fixture(params=[False, True], ids=["publisher-thread", "control-thread"])
def daemon_and_client(request: pytest.FixtureRequest) -> Iterator[tuple[Daemon, Client]]:
    port = free_port()
    daemon = Daemon(port, *(["--set", "telemetry.publish_on_control_thread=true"] if request.param else []))
    client = None
    try:
        deadline = time.monotonic() + 15
        while client is None:
            try:
                client = Client(port)
            except Exception:
                if time.monotonic() > deadline or daemon.proc.poll() is not None:
                    raise
                time.sleep(0.1)
        client.wait_state("IDLE", timeout_s=15)
        yield daemon, client
    finally:
        if client is not None:
            client.close()
        daemon.stop()


def test_telemetry_arrives_at_the_configured_rate_with_increasing_seq(daemon_and_client: tuple[Daemon, Client]) -> None:
    _, client = daemon_and_client
    n0 = len(client.seqs["pose"])
    time.sleep(2.0)
    for key in ("pose", "errors", "wheels"):
        seqs = client.seqs[key]
        assert all(b > a for a, b in itertools.pairwise(seqs)), f"{key} seq not increasing"
    received = len(client.seqs["pose"]) - n0
    assert 60 <= received <= 110, received  # 50 Hz for 2 s = 100; generous for a loaded machine
    pose = client.latest["pose"]
    assert set(pose) == {"t", "seq", "x_m", "y_m", "theta_rad", "v_m_s", "omega_rad_s"}
    wheels = client.latest["wheels"]
    assert set(wheels["right"]) == {"cmd_rad_s", "rad_s", "angle_rad"}


def test_every_command_changes_the_state_it_names(daemon_and_client: tuple[Daemon, Client]) -> None:
    _, client = daemon_and_client
    reply = client.query("trajectory", {"kind": "circle", "radius": 1.0, "speed": 0.2, "direction": "ccw"})
    assert reply["ok"] is True, reply
    status = client.wait_state("TRACKING")
    assert status["trajectory"]["kind"] == "circle"
    time.sleep(0.5)
    assert client.latest["pose"]["v_m_s"] > 0.1
    assert client.query("stop")["ok"] is True
    client.wait_state("IDLE")
    assert client.query("estop")["ok"] is True
    client.wait_state("ESTOP")
    refused = client.query("trajectory", {"kind": "line", "end": [1, 0], "speed": 0.1})
    assert refused["ok"] is False and "ESTOP" in refused["error"]
    assert client.query("reset")["ok"] is True
    client.wait_state("IDLE")
    assert client.query("pose", {"x_m": 1.0, "y_m": 2.0, "theta_rad": 0.5})["ok"] is True
    time.sleep(0.2)
    pose = client.latest["pose"]
    assert (pose["x_m"], pose["y_m"]) == pytest.approx((1.0, 2.0), abs=0.01)
    config = client.query("config")
    assert config["ok"] is True


@pytest.mark.parametrize(
    ("command", "payload", "reason"),
    [
        ("trajectory", {"kind": "line", "end": [1, 0], "speed": 99.0}, "speed"),
        ("trajectory", {"kind": "line", "end": [1, 0], "speed": 0.1, "colour": "red"}, "colour"),
        ("trajectory", {"kind": "waypoints", "points": [[i * 0.01, 0] for i in range(10_001)], "speed": 0.1},
         "10000"),
        ("trajectory", {"kind": "spiral", "speed": 0.1}, "kind"),
        ("pose", {"x_m": 1.0, "y_m": "north", "theta_rad": 0.0}, "y_m"),
    ],
)
def test_bad_commands_are_rejected_with_a_reason_and_counted(
    daemon_and_client: tuple[Daemon, Client], command: str, payload: Any, reason: str
) -> None:
    _, client = daemon_and_client
    before = client.latest["status"]["counters"]["rejected_commands"]
    reply = client.query(command, payload)
    assert reply["ok"] is False
    assert reason in reply["error"], reply
    time.sleep(0.7)  # the next 2 Hz status
    assert client.latest["status"]["counters"]["rejected_commands"] > before
    assert client.latest["status"]["state"] == "IDLE"  # a rejected command changes nothing


def test_non_finite_and_oversized_payloads_are_rejected(daemon_and_client: tuple[Daemon, Client]) -> None:
    _, client = daemon_and_client
    nan = client.query("pose", raw=b'{"x_m": NaN, "y_m": 0, "theta_rad": 0}')
    assert nan["ok"] is False
    big = client.query("trajectory", raw=b'{"kind": "line", "end": [1, 0], "speed": 0.1, "pad": "' +
                       b"x" * (1 << 20) + b'"}')
    assert big["ok"] is False
    assert "more than the limit of 1048576" in big["error"]


def test_cmd_vel_teleoperates_and_its_timeout_stops_the_robot(daemon_and_client: tuple[Daemon, Client]) -> None:
    _, client = daemon_and_client
    pub = client.session.declare_publisher(f"{PREFIX}/cmd_vel")
    # Teleoperate at 20 Hz until the robot is in TELEOP at the commanded speed (the 2 Hz status and
    # the acceleration limit take their time; a loaded machine more): judged on what the daemon
    # publishes, never on a fixed count of commands.
    deadline = time.monotonic() + 10.0
    while True:
        pub.put(json.dumps({"v_m_s": 0.2, "omega_rad_s": 0.0}))
        t_last = time.monotonic()  # no later than the daemon receives it: the timeout runs from then
        time.sleep(0.05)
        latest = client.latest
        if (latest.get("status", {}).get("state") == "TELEOP"
                and latest.get("pose", {}).get("v_m_s", 0.0) == pytest.approx(0.2, abs=0.03)):
            break
        assert time.monotonic() < deadline, f"not teleoperated at 0.2 m/s: {latest.get('status')}, {latest.get('pose')}"
    status = client.wait_state("IDLE", timeout_s=3.0)  # 0.5 s timeout, then a limited deceleration
    assert time.monotonic() - t_last >= 0.4
    assert status["fault"] is None
    time.sleep(0.5)
    assert abs(client.latest["pose"]["v_m_s"]) < 0.01
    pub.undeclare()


def test_liveliness_token_comes_within_2_s_and_goes_within_2_s_of_sigterm() -> None:
    port = free_port()
    # Subscribe first (as a peer listening for the daemon) so the token's appearance is seen live.
    watcher = open_session({"mode": "peer", "listen/endpoints": [f"tcp/127.0.0.1:{port}"],
                            "scouting/multicast/enabled": False}, None)
    events: list[tuple[float, str]] = []
    sub = watcher.liveliness().declare_subscriber(f"{PREFIX}/alive", lambda s: events.append(
        (time.monotonic(), str(s.kind))))
    zenoh_cfg = (f'telemetry.zenoh={{mode: peer, connect/endpoints: ["tcp/127.0.0.1:{port}"], '
                 'listen/endpoints: [], scouting/multicast/enabled: false}')
    t0 = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "wmr_drive.cli", "run", "--config", str(REPO / "config" / "sim.yaml"),
         "--set", f"bus.channel=wmr-alive-{uuid.uuid4().hex[:8]}", "--set", zenoh_cfg],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=REPO,
    )
    try:
        deadline = t0 + 10
        while not any("PUT" in k for _, k in events) and time.monotonic() < deadline:
            time.sleep(0.02)
        put = [t for t, k in events if "PUT" in k]
        assert put, "no liveliness token"
        assert put[0] - t0 < 2.0, f"token after {put[0] - t0:.2f} s"
        t_term = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=10)
        deadline = time.monotonic() + 3
        while not any("DELETE" in k for _, k in events) and time.monotonic() < deadline:
            time.sleep(0.02)
        gone = [t for t, k in events if "DELETE" in k]
        assert gone, "token never disappeared"
        assert gone[0] - t_term < 2.0
        assert proc.returncode == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        sub.undeclare()
        close_session(watcher)


def test_teleop_speeds_beyond_the_limits_are_ignored_and_counted(daemon_and_client: tuple[Daemon, Client]) -> None:
    _, client = daemon_and_client
    before = client.latest["status"]["counters"]["rejected_commands"]
    pub = client.session.declare_publisher(f"{PREFIX}/cmd_vel")
    for _ in range(5):
        pub.put(json.dumps({"v_m_s": 50.0, "omega_rad_s": 0.0}))
        pub.put(json.dumps({"v_m_s": math.inf, "omega_rad_s": 0.0}).replace("Infinity", "1e999"))
        time.sleep(0.05)
    deadline = time.monotonic() + 3.0  # the next status (2 Hz) carries the count
    while time.monotonic() < deadline and client.latest["status"]["counters"]["rejected_commands"] < before + 10:
        time.sleep(0.05)
    status = client.latest["status"]
    assert status["counters"]["rejected_commands"] >= before + 10, status["counters"]
    assert status["state"] != "TELEOP", status  # none of them was obeyed
    pub.undeclare()
