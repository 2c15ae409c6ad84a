"""Support for the telemetry tests: a FakeDaemon, free ports, and the scripts run as subprocesses.

`python telemetry_helpers.py serve --port P ...` runs a FakeDaemon (100 Hz sample thread) behind a
real TelemetryServer on its own Zenoh peer session listening on tcp/127.0.0.1:P, prints READY,
and on SIGTERM stops the server and closes the session. `... subscribe --port P --key K` is a
plain subscriber that prints READY (the frozen-subscriber test SIGSTOPs it).

The fake reports what it was asked to do through its status counters (`calls_<command>`) so a
test in another process can see whether a command reached the daemon.
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import zenoh

from wmr_drive.runtime.api import CommandError, CycleSample, StatusSnapshot
from wmr_drive.telemetry.session import client_mapping, close_session, open_session

HERE = Path(__file__).resolve()
REPO = HERE.parents[2]
LOOP_RATE_HZ = 100.0
MAX_WAYPOINTS = 10_000  # as the daemon's trajectories module
MAX_SPEED_M_S = 1.5  # limits.linear_speed_m_s default
SMALL_BUF = 65536  # bytes, TCP socket buffer for the frozen-subscriber test


def free_port() -> int:
    """A TCP port that was free on 127.0.0.1 a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def peer_mapping(port: int) -> dict[str, Any]:
    return {
        "mode": "peer",
        "listen/endpoints": [f"tcp/127.0.0.1:{port}"],
        "connect/endpoints": [],
        "scouting/multicast/enabled": False,
        "scouting/gossip/enabled": False,
    }


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


class FakeDaemon:
    """DaemonCommands with a 100 Hz thread producing CycleSamples and a record of every call."""

    def __init__(self, rate_hz: float = LOOP_RATE_HZ) -> None:
        self._period_s = 1.0 / rate_hz
        self._lock = threading.Lock()
        self._event = threading.Event()
        self._stop = threading.Event()
        self._sample: CycleSample | None = None
        self.calls: Counter[str] = Counter()
        self.state = "IDLE"
        self.trajectory: dict[str, Any] | None = None
        self.pose = (0.0, 0.0, 0.0)
        self.vel = (0.0, 0.0)
        self.lateness_s: list[float] = []  # per cycle, how late the loop woke (for the freeze test)
        self._thread = threading.Thread(target=self._loop, name="fake-loop", daemon=True)

    def start(self) -> FakeDaemon:
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)

    def _loop(self) -> None:
        seq = 0
        deadline_s = time.monotonic()
        while not self._stop.is_set():
            now_s = time.monotonic()
            self.lateness_s.append(max(0.0, now_s - deadline_s))
            seq += 1
            with self._lock:
                x, y, th = self.pose
                v, w = self.vel
                x += v * math.cos(th) * self._period_s
                y += v * math.sin(th) * self._period_s
                th += w * self._period_s
                self.pose = (x, y, th)
                state = self.state
            # The reference runs 0.1 m ahead along x; errors follow from it (made-up but distinct values).
            self._sample = CycleSample(
                seq=seq, t_s=now_s, wall_time_s=time.time(), x_m=x, y_m=y, theta_rad=th, v_m_s=v,
                omega_rad_s=w, x_ref_m=x + 0.1, y_ref_m=y, theta_ref_rad=th, along_track_m=0.1,
                cross_track_m=0.02, distance_m=0.102, heading_rad=0.01, right_cmd_rad_s=1.5,
                right_rad_s=1.4, right_angle_rad=seq * 0.014, left_cmd_rad_s=1.25, left_rad_s=1.2,
                left_angle_rad=seq * 0.012, state=state,
            )
            self._after_cycle(self._sample, now_s)
            deadline_s += self._period_s
            self._stop.wait(max(0.0, deadline_s - time.monotonic()))

    def _after_cycle(self, sample: CycleSample, now_s: float) -> None:
        """Where a real loop calls its sample consumers (LoopCallingFakeDaemon)."""

    def _set_state(self, state: str) -> None:
        with self._lock:
            changed = state != self.state
            self.state = state
        if changed:
            self._event.set()

    # --- DaemonCommands ---

    def start_trajectory(self, spec: Mapping[str, Any]) -> dict[str, Any]:
        points = spec.get("points")
        if isinstance(points, list) and len(points) > MAX_WAYPOINTS:
            raise CommandError(f"points: more than {MAX_WAYPOINTS} waypoints")
        speed = spec.get("speed", 0.1)
        if not isinstance(speed, int | float) or not 0 < speed <= MAX_SPEED_M_S:
            raise CommandError(f"speed: expected 0 < speed <= {MAX_SPEED_M_S} m/s")
        self.calls["start_trajectory"] += 1
        with self._lock:
            self.trajectory = {"kind": spec["kind"], "progress": 0.0}
            self.vel = (float(speed), 0.0)
        self._set_state("TRACKING")
        return {"trajectory": dict(self.trajectory)}

    def stop(self) -> dict[str, Any]:
        self.calls["stop"] += 1
        with self._lock:
            self.vel = (0.0, 0.0)
            self.trajectory = None
        self._set_state("IDLE")
        return {"state": "IDLE"}

    def estop(self) -> dict[str, Any]:
        self.calls["estop"] += 1
        with self._lock:
            self.vel = (0.0, 0.0)
        self._set_state("ESTOP")
        return {"state": "ESTOP"}

    def reset(self) -> dict[str, Any]:
        if self.state not in ("ESTOP", "FAULT"):
            raise CommandError(f"nothing to reset: state is {self.state}")
        self.calls["reset"] += 1
        self._set_state("IDLE")
        return {"state": "IDLE"}

    def set_pose(self, x_m: float, y_m: float, theta_rad: float) -> dict[str, Any]:
        self.calls["set_pose"] += 1
        with self._lock:
            self.pose = (x_m, y_m, theta_rad)
        return {"pose": [x_m, y_m, theta_rad]}

    def running_config(self) -> dict[str, Any]:
        self.calls["running_config"] += 1
        return {"robot": {"id": "fake"}, "control": {"rate_hz": LOOP_RATE_HZ}}

    def cmd_vel(self, v_m_s: float, omega_rad_s: float) -> None:
        self.calls["cmd_vel"] += 1
        with self._lock:
            self.vel = (v_m_s, omega_rad_s)
        self._set_state("TELEOP")

    def latest_sample(self) -> CycleSample | None:
        return self._sample

    def status(self) -> StatusSnapshot:
        with self._lock:
            counters = {"bad_frames": 0, **{f"calls_{k}": n for k, n in self.calls.items()}}
            return StatusSnapshot(
                state=self.state, fault=None, controller="kanayama", trajectory=self.trajectory,
                loop={"rate_hz": LOOP_RATE_HZ, "lateness_p99_us": 150.0, "cycle_p99_us": 80.0, "overruns": 0},
                drives={"right": {"state": "CLOSED_LOOP_CONTROL", "error": 0},
                        "left": {"state": "CLOSED_LOOP_CONTROL", "error": 0}},
                counters=counters,
            )

    def state_changed_event(self) -> threading.Event:
        return self._event


class LoopCallingFakeDaemon(FakeDaemon):
    """A FakeDaemon that also offers `sample_call`, as the real daemon does: the fake loop thread
    itself calls each consumer at its rate, after the cycle (so a consumer that blocks shows in
    the loop's lateness)."""

    def __init__(self, rate_hz: float = LOOP_RATE_HZ) -> None:
        super().__init__(rate_hz)
        self._calls: list[list[Any]] = []  # [period_s, next_t_s, consumer]

    def sample_call(self, period_s: float, consumer: Any) -> Any:
        entry: list[Any] = [period_s, None, consumer]
        self._calls = [*self._calls, entry]
        return lambda: setattr(self, "_calls", [c for c in self._calls if c is not entry])

    def _after_cycle(self, sample: CycleSample, now_s: float) -> None:
        for entry in self._calls:
            period_s, next_t_s, consumer = entry
            if next_t_s is not None and now_s < next_t_s - 0.5 * self._period_s:
                continue
            entry[1] = (now_s if next_t_s is None or now_s > next_t_s + period_s else next_t_s) + period_s
            consumer(sample)


class FakeLocalizationDaemon(FakeDaemon):
    """FakeDaemon with localization on: the server subscribes to `<prefix>/fix`; fixes are counted (calls_fix)."""

    accepts_fixes = True

    def fix(self, x_m: float, y_m: float, theta_rad: float | None = None, t_capture_s: float | None = None,
            std_xy_m: float | None = None, std_theta_rad: float | None = None, source: str = "") -> None:
        with self._lock:
            self.calls["fix"] += 1

    def calibration(self) -> dict[str, Any]:
        self.calls["calibration"] += 1
        return {"configured": {}, "estimated": {}}


# --- subprocess management (used by the tests) ---------------------------------------------


def spawn(*args: str, env: Mapping[str, str] | None = None) -> subprocess.Popen[str]:
    """This script with arguments, stdout piped as text, in its own process group."""
    return subprocess.Popen(
        [sys.executable, str(HERE), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, env={**os.environ, **(env or {})}, start_new_session=True,
    )


def wait_ready(proc: subprocess.Popen[str], timeout_s: float = 10.0) -> None:
    """Block until the child prints READY (raises with its stderr if it dies or is too slow)."""
    assert proc.stdout is not None
    done = threading.Event()
    lines: list[str] = []

    def reader() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line)
            if line.strip() == "READY":
                done.set()
                return

    threading.Thread(target=reader, daemon=True).start()
    if not done.wait(timeout_s):
        stop_process(proc)
        err = proc.stderr.read() if proc.stderr else ""
        raise RuntimeError(f"child not ready within {timeout_s} s; stdout {lines!r}; stderr {err[-2000:]}")


def stop_process(proc: subprocess.Popen[str], sig: int = signal.SIGTERM, timeout_s: float = 5.0) -> int:
    """Signal the child (resuming it if stopped) and reap it; SIGKILL if it does not exit in time."""
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.kill(proc.pid, signal.SIGCONT)
            os.kill(proc.pid, sig)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout_s)
    for stream in (proc.stdout, proc.stderr):
        if stream is not None:
            with contextlib.suppress(Exception):
                stream.close()
    return int(proc.returncode)


@contextlib.contextmanager
def server(*extra: str, prefix: str = "wmr/fake") -> Iterator[tuple[subprocess.Popen[str], int]]:
    """A `serve` child on a free port, ready; stopped with SIGTERM afterwards."""
    port = free_port()
    proc = spawn("serve", "--port", str(port), "--prefix", prefix, *extra)
    try:
        wait_ready(proc)
        yield proc, port
    finally:
        stop_process(proc)


@contextlib.contextmanager
def client(port: int) -> Iterator[zenoh.Session]:
    session = open_session(client_mapping(endpoint(port)), None)
    try:
        yield session
    finally:
        close_session(session)


def run_cli(module: str, *args: str, timeout_s: float = 20.0) -> subprocess.CompletedProcess[str]:
    """`python -m wmr_drive.<module> args...`, captured."""
    return subprocess.run(
        [sys.executable, "-m", f"wmr_drive.cli.{module}", *args], capture_output=True, text=True,
        timeout=timeout_s, cwd=REPO,
    )


# --- the child processes -----------------------------------------------------------------------


def _serve(argv: list[str]) -> int:
    from wmr_drive.telemetry.ros2_keys import Ros2Settings
    from wmr_drive.telemetry.server import TelemetryServer

    p = argparse.ArgumentParser()
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--dial", action="store_true", help="connect to --port instead of listening on it")
    p.add_argument("--prefix", default="wmr/fake")
    p.add_argument("--rate-hz", type=float, default=50.0)
    p.add_argument("--status-rate-hz", type=float, default=2.0)
    p.add_argument("--zenoh-config", default=None)
    p.add_argument("--ros2", action="store_true")
    p.add_argument("--ros2-prefix", default="")
    p.add_argument("--ros2-layout", default="bridge", choices=("bridge", "rmw_zenoh"))
    p.add_argument("--ros2-cmd-vel-type", default="auto", choices=("twist", "twist_stamped", "auto"))
    p.add_argument("--ros2-no-tf", action="store_true")
    p.add_argument("--localization", action="store_true", help="a daemon with localization (<prefix>/fix)")
    args = p.parse_args(argv)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    if args.zenoh_config:
        session = open_session(None, args.zenoh_config, {"listen/endpoints": [endpoint(args.port)]})
    elif args.dial:
        mapping = {**peer_mapping(args.port), "listen/endpoints": [], "connect/endpoints": [endpoint(args.port)]}
        session = open_session(mapping, None)
    else:
        session = open_session(peer_mapping(args.port), None)
    daemon = (FakeLocalizationDaemon() if args.localization else FakeDaemon()).start()
    ros2 = Ros2Settings(prefix=args.ros2_prefix, key_layout=args.ros2_layout, cmd_vel_type=args.ros2_cmd_vel_type,
                        publish_tf=not args.ros2_no_tf) if args.ros2 else None
    server = TelemetryServer(daemon, session, args.prefix, args.rate_hz, args.status_rate_hz, ros2=ros2)
    try:
        server.start()
        print("READY", flush=True)
        stop.wait()
    finally:
        server.stop()
        daemon.close()
        close_session(session)
    return 0


def _subscribe(argv: list[str]) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--key", required=True)
    args = p.parse_args(argv)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    # Small socket buffers: a frozen reader's backlog fills the sender's queue within milliseconds.
    session = open_session({**client_mapping(endpoint(args.port)), "transport/link/tcp/so_rcvbuf": SMALL_BUF}, None)
    received = [0]

    def on_sample(sample: zenoh.Sample) -> None:
        received[0] += 1

    sub = session.declare_subscriber(args.key, on_sample)
    try:
        print("READY", flush=True)
        stop.wait()
    finally:
        sub.undeclare()
        close_session(session)
    return 0


def _blast(argv: list[str]) -> int:
    """Put 64 KiB blobs (DROP) on --key about every millisecond until SIGTERM."""
    p = argparse.ArgumentParser()
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--key", required=True)
    args = p.parse_args(argv)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    session = open_session(client_mapping(endpoint(args.port)), None)
    publisher = session.declare_publisher(args.key, congestion_control=zenoh.CongestionControl.DROP)
    blob = b"x" * 65536
    try:
        print("READY", flush=True)
        while not stop.is_set():
            publisher.put(blob)
            time.sleep(0.001)
    finally:
        publisher.undeclare()
        close_session(session)
    return 0


def _foxglove_subscribe(argv: list[str]) -> int:
    """A Foxglove WebSocket client subscribed to every channel, reading until SIGTERM (the stall
    test SIGSTOPs it); prints READY, and at the end its frame count and longest gap between poses."""
    import json
    import struct

    from websockets.sync.client import connect

    p = argparse.ArgumentParser()
    p.add_argument("--port", type=int, required=True)
    args = p.parse_args(argv)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # a stopped reader fills it at once
    sock.connect(("127.0.0.1", args.port))
    frames, pose_times = 0, []
    with connect(f"ws://127.0.0.1:{args.port}", sock=sock, subprotocols=["foxglove.sdk.v1"], max_size=None,
                 max_queue=1, close_timeout=1.0) as ws:
        ws.recv(timeout=5)  # serverInfo
        channels = json.loads(ws.recv(timeout=5))["channels"]
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": c["id"], "channelId": c["id"]}
                                                                  for c in channels]}))
        pose_id = next(c["id"] for c in channels if c["topic"] == "/pose")
        print("READY", flush=True)
        while not stop.is_set():
            try:
                frame = ws.recv(timeout=0.1)
            except TimeoutError:
                continue
            if isinstance(frame, bytes) and frame[0] == 0x01:
                frames += 1
                sub_id, log_time_ns = struct.unpack_from("<IQ", frame, 1)
                if sub_id == pose_id:
                    pose_times.append(log_time_ns)
        gap_ms = max((b - a for a, b in itertools.pairwise(pose_times)), default=0) / 1e6
        print(f"frames {frames} max_pose_gap_ms {gap_ms:.0f}", flush=True)
    return 0


if __name__ == "__main__":
    modes = {"serve": _serve, "subscribe": _subscribe, "blast": _blast, "foxglove-subscribe": _foxglove_subscribe}
    sys.exit(modes[sys.argv[1]](sys.argv[2:]))
