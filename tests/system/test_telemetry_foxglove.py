"""The Foxglove WebSocket server against a plain `websockets` client (the Foxglove protocol by hand).

A FakeDaemon (100 Hz) and the FoxgloveServer run in this process; the fake remembers every sample
it handed out, so each pose message can be checked against the exact sample it came from. The
protocol (foxglove.sdk.v1): JSON `serverInfo` and `advertise` text frames; a client sends
`subscribe`; data frames are binary: opcode 0x01, uint32 subscription id, uint64 log time [ns],
then the message (JSON here).
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import signal
import socket
import struct
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("foxglove")
pytest.importorskip("websockets")

from websockets.sync.client import ClientConnection, connect

from wmr_drive.runtime.api import CycleSample
from wmr_drive.telemetry.foxglove_schemas import channel_specs
from wmr_drive.telemetry.foxglove_server import FoxgloveServer
from wmr_drive.telemetry.ros2 import stamp_of

sys.path.insert(0, str(Path(__file__).resolve().parent))
import telemetry_helpers as th

RATE_HZ = 50.0
FAST_HZ = 400.0
SUBPROTOCOL = "foxglove.sdk.v1"


class RecordingDaemon(th.FakeDaemon):
    """A FakeDaemon that keeps every sample it handed to a publisher, by time stamp."""

    def __init__(self) -> None:
        super().__init__()
        self.handed: dict[tuple[int, int], CycleSample] = {}

    def latest_sample(self) -> CycleSample | None:
        sample = super().latest_sample()
        if sample is not None:
            self.handed[stamp_of(sample.wall_time_s)] = sample
        return sample


@contextlib.contextmanager
def _open(port: int, rcvbuf: int | None = None,
          max_queue: int | None = 16) -> Iterator[tuple[ClientConnection, dict[str, Any]]]:
    """A connected client, past serverInfo and advertise: (connection, channels by topic)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    if rcvbuf is not None:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    sock.connect(("127.0.0.1", port))
    with connect(f"ws://127.0.0.1:{port}", sock=sock, subprotocols=[SUBPROTOCOL], max_size=None,
                 max_queue=max_queue, open_timeout=5) as ws:
        assert json.loads(ws.recv(timeout=5))["op"] == "serverInfo"
        advertise = json.loads(ws.recv(timeout=5))
        assert advertise["op"] == "advertise"
        yield ws, {c["topic"]: c for c in advertise["channels"]}


def _subscribe(ws: ClientConnection, channels: dict[str, Any], topics: list[str]) -> dict[int, str]:
    subs = {i: topic for i, topic in enumerate(topics, start=1)}
    ws.send(json.dumps({"op": "subscribe",
                        "subscriptions": [{"id": i, "channelId": channels[t]["id"]} for i, t in subs.items()]}))
    return subs


def _frames(ws: ClientConnection, subs: dict[int, str], duration_s: float) -> list[tuple[str, int, dict[str, Any]]]:
    """(topic, log time ns, message) of every data frame received for duration_s."""
    out = []
    end = time.monotonic() + duration_s
    while (left := end - time.monotonic()) > 0:
        try:
            frame = ws.recv(timeout=left)
        except TimeoutError:
            break
        if isinstance(frame, bytes) and frame[0] == 0x01:
            sub_id, log_time_ns = struct.unpack_from("<IQ", frame, 1)
            out.append((subs[sub_id], log_time_ns, json.loads(frame[13:])))
    return out


@pytest.fixture
def served() -> Any:
    daemon = RecordingDaemon().start()
    daemon.cmd_vel(0.8, 0.4)  # moving: every pose differs, the paths grow
    server = FoxgloveServer(daemon, "127.0.0.1", th.free_port(), RATE_HZ, 2.0)
    server.start()
    try:
        yield daemon, server
    finally:
        server.stop()
        daemon.close()


def test_channels_are_advertised_with_their_json_schemas(served: Any) -> None:
    _, server = served
    with _open(server.port) as (_ws, channels):
        for spec in channel_specs():
            c = channels[spec.topic]
            assert (c["encoding"], c["schemaEncoding"], c["schemaName"]) == ("json", "jsonschema", spec.schema_name)
            assert json.loads(c["schema"]) == spec.schema and spec.schema["title"] == spec.schema_name
        assert len(channels) == len(channel_specs())


def test_pose_messages_are_the_daemons_poses_at_the_telemetry_rate(served: Any) -> None:
    daemon, server = served
    with _open(server.port) as (ws, channels):
        subs = _subscribe(ws, channels, ["/pose"])
        _frames(ws, subs, 0.3)  # the subscription settles
        frames = _frames(ws, subs, 2.0)
    assert {topic for topic, _, _ in frames} == {"/pose"}
    assert 0.8 * 2.0 * RATE_HZ <= len(frames) <= 1.1 * 2.0 * RATE_HZ, len(frames)
    log_times = np.array([t for _, t, _ in frames], dtype=np.int64)
    assert np.all(np.diff(log_times) > 0)
    assert np.median(np.diff(log_times)) / 1e9 == pytest.approx(1.0 / RATE_HZ, rel=0.15)
    for _, log_time_ns, msg in frames:
        stamp = (msg["timestamp"]["sec"], msg["timestamp"]["nsec"])
        assert log_time_ns == stamp[0] * 1_000_000_000 + stamp[1]
        sample = daemon.handed[stamp]  # a sample the daemon handed out, to the nanosecond
        assert msg["frame_id"] == "odom"
        position, q = msg["pose"]["position"], msg["pose"]["orientation"]
        assert (position["x"], position["y"], position["z"]) == (sample.x_m, sample.y_m, 0.0)
        assert 2 * np.arctan2(q["z"], q["w"]) == pytest.approx(np.angle(np.exp(1j * sample.theta_rad)), abs=1e-12)
        assert (q["x"], q["y"]) == (0.0, 0.0)


def test_a_late_subscriber_gets_the_whole_driven_path_then_its_growth(served: Any) -> None:
    _daemon, server = served
    time.sleep(1.0)  # the path grows before anyone looks
    with _open(server.port) as (ws, channels):
        subs = _subscribe(ws, channels, ["/path/driven"])
        frames = _frames(ws, subs, 0.6)
    first = frames[0][2]
    points = [p for e in first["entities"] for line in e["lines"] for p in line["points"]]
    assert len(points) >= 30  # ~1 s at 0.8 m/s, a point every >= 5 mm: replayed in full
    steps = [np.hypot(b["x"] - a["x"], b["y"] - a["y"]) for a, b in itertools.pairwise(points)]
    assert min(steps) >= 0.005 - 1e-12
    later = frames[-1][2]
    assert len(later["entities"]) == 1  # then only the growing entity is re-sent
    assert later["entities"][0]["lines"][0]["points"][-1]["x"] != points[-1]["x"]


FREE_S = 1.5  # the baseline phase, no client
STALL_S = 4.0  # the stopped-client phase: long enough to fill every buffer on a loaded machine


def _phase(daemon: th.FakeDaemon, server: FoxgloveServer, seconds: float) -> tuple[int, float, float]:
    """(samples published, loop lateness p99 s, loop lateness max s) over one phase."""
    published0, start = server.published, len(daemon.lateness_s)
    time.sleep(seconds)
    lateness = np.array(daemon.lateness_s[start:])
    return server.published - published0, float(np.percentile(lateness, 99)), float(lateness.max())


def test_a_client_that_never_reads_leaves_the_control_loop_and_the_publisher_alone() -> None:
    """A client in a child process subscribes to every channel and is SIGSTOPped at once (it never
    reads again: its socket buffers stay small and fill within a second); the phase without any
    client is this run's baseline."""
    # 400 Hz loop and telemetry (~3 MB/s with both paths growing): the few MB of socket buffers
    # between the server and the stopped client fill within the phase, then the server's own
    # per-client backlog does, and from then on it drops messages for that client.
    daemon = th.FakeDaemon(rate_hz=FAST_HZ).start()
    daemon.cmd_vel(4.0, 2.0)
    server = FoxgloveServer(daemon, "127.0.0.1", th.free_port(), FAST_HZ, 2.0)
    server.start()
    child = None
    try:
        free = _phase(daemon, server, FREE_S)
        child = th.spawn("foxglove-subscribe", "--port", str(server.port))
        th.wait_ready(child)
        os.kill(child.pid, signal.SIGSTOP)
        stalled = _phase(daemon, server, STALL_S)
        log_max_s = server.log_max_s
        os.kill(child.pid, signal.SIGCONT)
        time.sleep(1.0)  # it reads what the server still held for it, then the new messages
        os.kill(child.pid, signal.SIGTERM)
        out, _ = child.communicate(timeout=10)
    finally:
        if child is not None:
            th.stop_process(child)
        server.stop()
        daemon.close()
    print(f"no client: published {free[0]}, loop lateness p99 {free[1] * 1e3:.2f} ms max {free[2] * 1e3:.2f} ms")
    print(f"stalled client: published {stalled[0]}, loop lateness p99 {stalled[1] * 1e3:.2f} ms "
          f"max {stalled[2] * 1e3:.2f} ms; longest log call {log_max_s * 1e3:.2f} ms; client: {out.strip()}")
    # The stall really filled every buffer: the server dropped messages for that client (instead
    # of holding them, or waiting): after it resumed, its poses jump over most of the stall.
    gap_ms = float(out.split("max_pose_gap_ms")[1])
    assert gap_ms > 300, out
    # A phase STALL_S / FREE_S as long: about that many times the samples if nothing waits on the
    # client (a publisher blocked by it would publish next to nothing once the buffers are full);
    # half, since a loaded shared machine slows a 400 Hz publisher by itself.
    assert stalled[0] >= 0.5 * (STALL_S / FREE_S) * free[0], (free, stalled)
    assert log_max_s < 0.1, log_max_s  # handing a message to the SDK never waits for a client
    # The loop thread never touches the network (sanity bounds: the machine is shared).
    assert stalled[1] < 2 * free[1] + 0.005, (free, stalled)
    assert stalled[2] < 0.5, stalled
