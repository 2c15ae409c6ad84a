"""The real daemon (`wmr-drive run` on the embedded simulator) driven from ROS 2 and watched in Foxglove.

A Twist, then a TwistStamped stream published here on the bridge key `cmd_vel` (CDR by rosbags)
must drive the simulated robot (state TELEOP, /odom's twist and pose follow) and stop it when
the stream stops (`safety.cmd_vel_timeout_s`); /odom is decoded with rosbags. The same daemon
serves Foxglove on a free port: a WebSocket client sees its channels and its pose.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("rosbags")
pytest.importorskip("foxglove")
pytest.importorskip("websockets")

import zenoh
from rosbags.typesys import Stores, get_typestore
from websockets.sync.client import connect

from tests.system.telemetry_helpers import free_port
from wmr_drive.telemetry import ros2
from wmr_drive.telemetry.session import client_mapping, close_session, open_session

REPO = Path(__file__).resolve().parents[2]
PREFIX = "wmr/sim1"
STORE = get_typestore(Stores.ROS2_JAZZY)
TIMEOUT_S = 0.5  # safety.cmd_vel_timeout_s


class Robot:
    """The daemon process and a Zenoh client holding its latest status and /odom."""

    def __init__(self) -> None:
        self.zenoh_port, self.foxglove_port = free_port(), free_port()
        zenoh_cfg = (f'telemetry.zenoh={{mode: peer, listen/endpoints: ["tcp/127.0.0.1:{self.zenoh_port}"], '
                     'scouting/multicast/enabled: false}')
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "wmr_drive.cli", "run", "--config", str(REPO / "config" / "sim.yaml"),
             "--set", f"bus.channel=wmr-ros2-{uuid.uuid4().hex[:8]}", "--set", zenoh_cfg,
             "--set", "telemetry.ros2={enabled: true}", "--set", "telemetry.status_rate_hz=10",
             "--set", f"telemetry.foxglove={{port: {self.foxglove_port}}}",
             "--set", f"safety.cmd_vel_timeout_s={TIMEOUT_S}"],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=REPO,
            env=dict(os.environ, PYTHONUNBUFFERED="1"),
        )
        self.session: zenoh.Session | None = None
        self._lock = threading.Lock()
        self.status: dict[str, Any] = {}
        self.odom: Any = None
        self.odom_count = 0

    def connect(self, timeout_s: float = 15.0) -> None:
        deadline = time.monotonic() + timeout_s
        while self.session is None:
            try:
                self.session = open_session(client_mapping(f"tcp/127.0.0.1:{self.zenoh_port}"), None)
            except Exception:
                if time.monotonic() > deadline or self.proc.poll() is not None:
                    raise
                time.sleep(0.1)
        self.session.declare_subscriber(f"{PREFIX}/status", self._on_status)
        self.session.declare_subscriber("odom", self._on_odom)

    def _on_status(self, sample: zenoh.Sample) -> None:
        with self._lock:
            self.status = json.loads(sample.payload.to_bytes())

    def _on_odom(self, sample: zenoh.Sample) -> None:
        msg = STORE.deserialize_cdr(sample.payload.to_bytes(), ros2.ODOMETRY)
        with self._lock:
            self.odom, self.odom_count = msg, self.odom_count + 1

    def wait_state(self, state: str, timeout_s: float = 5.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.status.get("state") == state:
                return
            time.sleep(0.01)
        raise AssertionError(f"state {state} not reached; last status {self.status}")

    def stop(self) -> str:
        if self.session is not None:
            close_session(self.session)
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            out, _ = self.proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, _ = self.proc.communicate()
        return out


@pytest.fixture
def robot() -> Iterator[Robot]:
    r = Robot()
    try:
        r.connect()
        r.wait_state("IDLE", timeout_s=15)
        deadline = time.monotonic() + 5.0
        while r.odom is None and time.monotonic() < deadline:
            time.sleep(0.01)
        yield r
    finally:
        out = r.stop()
        print(out[-3000:])


def _twist(v: float, w: float) -> Any:
    vec = STORE.types["geometry_msgs/msg/Vector3"]
    return STORE.types[ros2.TWIST](linear=vec(x=v, y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=w))


def _payload(stamped: bool, v: float, w: float) -> bytes:
    if not stamped:
        return bytes(STORE.serialize_cdr(_twist(v, w), ros2.TWIST))
    sec, nanosec = ros2.stamp_of(time.time())
    header = STORE.types["std_msgs/msg/Header"](
        stamp=STORE.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id="base_link")
    msg = STORE.types[ros2.TWIST_STAMPED](header=header, twist=_twist(v, w))
    return bytes(STORE.serialize_cdr(msg, ros2.TWIST_STAMPED))


def _drive(robot: Robot, stamped: bool, v: float, w: float, duration_s: float) -> None:
    """Publish cmd_vel at 20 Hz, as Nav2's controller server does, for duration_s."""
    assert robot.session is not None
    publisher = robot.session.declare_publisher("cmd_vel")
    try:
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            publisher.put(_payload(stamped, v, w))
            time.sleep(0.05)
    finally:
        publisher.undeclare()


@pytest.mark.parametrize(("stamped", "v", "w"), [(False, 0.3, 0.0), (True, -0.2, 0.4)], ids=["Twist", "TwistStamped"])
def test_ros_cmd_vel_drives_the_robot_and_the_timeout_stops_it(robot: Robot, stamped: bool, v: float, w: float) -> None:
    x0 = robot.odom.pose.pose.position.x
    _drive(robot, stamped, v, w, 1.5)
    assert robot.status["state"] == "TELEOP"
    twist = robot.odom.twist.twist
    # Measured (dead-reckoned) body speeds after 1.5 s: the commanded ones, within the motor lag.
    assert twist.linear.x == pytest.approx(v, abs=0.03) and twist.angular.z == pytest.approx(w, abs=0.05)
    moved_m = abs(robot.odom.pose.pose.position.x - x0)
    assert moved_m > 0.2 * abs(v), moved_m
    stopped_at = time.monotonic()
    robot.wait_state("IDLE", timeout_s=TIMEOUT_S + 1.0)  # the stream stopped: the daemon stops by itself
    assert time.monotonic() - stopped_at >= TIMEOUT_S - 0.15
    time.sleep(0.5)  # decelerated within the limits meanwhile
    final = robot.odom.twist.twist
    assert abs(final.linear.x) < 0.01 and abs(final.angular.z) < 0.02
    assert robot.status["counters"]["rejected_commands"] == 0


def test_foxglove_shows_the_running_daemon(robot: Robot) -> None:
    url = f"ws://127.0.0.1:{robot.foxglove_port}"
    with connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None, open_timeout=5) as ws:
        assert json.loads(ws.recv(timeout=5))["op"] == "serverInfo"
        advertise = json.loads(ws.recv(timeout=5))
        channels = {c["topic"]: c for c in advertise["channels"]}
        assert {"/pose", "/tf", "/path/driven", "/path/reference", "/errors", "/wheels", "/status"} <= set(channels)
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": channels["/pose"]["id"]}]}))
        while True:
            frame = ws.recv(timeout=5)
            if isinstance(frame, bytes) and frame[0] == 1:
                break
    (sub_id, log_time_ns) = struct.unpack_from("<IQ", frame, 1)
    pose = json.loads(frame[13:])
    assert sub_id == 1 and pose["frame_id"] == "odom"
    odom = robot.odom.pose.pose
    assert pose["pose"]["position"]["x"] == pytest.approx(odom.position.x, abs=1e-3)
    assert abs(log_time_ns / 1e9 - time.time()) < 5.0
    assert math.isclose(pose["pose"]["orientation"]["w"] ** 2 + pose["pose"]["orientation"]["z"] ** 2, 1.0)


def _run_expecting_config_error(*sets: str) -> str:
    port = free_port()
    zenoh_cfg = (f'telemetry.zenoh={{mode: peer, listen/endpoints: ["tcp/127.0.0.1:{port}"], '
                 'scouting/multicast/enabled: false}')
    args = [sys.executable, "-m", "wmr_drive.cli", "run", "--config", str(REPO / "config" / "sim.yaml"),
            "--set", f"bus.channel=wmr-ros2-{uuid.uuid4().hex[:8]}", "--set", zenoh_cfg]
    for item in sets:
        args += ["--set", item]
    done = subprocess.run(args, capture_output=True, text=True, cwd=REPO, timeout=30)
    assert done.returncode == 2, (done.returncode, done.stderr[-2000:])
    return done.stderr


def test_a_ros_cmd_vel_key_on_the_json_one_or_a_busy_foxglove_port_is_a_config_error() -> None:
    err = _run_expecting_config_error("telemetry.ros2={enabled: true, prefix: wmr/sim1}")
    assert "telemetry.ros2:" in err and "JSON cmd_vel key" in err
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        err = _run_expecting_config_error(f"telemetry.foxglove={{port: {busy.getsockname()[1]}}}")
    assert "telemetry.foxglove: cannot serve on 127.0.0.1:" in err
