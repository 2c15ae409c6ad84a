"""TelemetryServer in its own process (FakeDaemon behind it), driven from this process over Zenoh."""

from __future__ import annotations

import itertools
import json
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh

from wmr_drive.telemetry.session import close_session, open_session

sys.path.insert(0, str(Path(__file__).resolve().parent))
import telemetry_helpers as th

PREFIX = "wmr/fake"
RATE_HZ = 50.0
# Periodic status only every 10 s: a status seen within 1 s of a command was sent for the command.
STATUS_RATE_HZ = 0.1


class Feed:
    """Every JSON sample on `<prefix>/<topic>` for the given topics, in arrival order."""

    def __init__(self, session: zenoh.Session, topics: tuple[str, ...] = ("pose", "errors", "wheels", "status")):
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self.samples: dict[str, list[dict[str, Any]]] = {t: [] for t in topics}
        self.encodings: set[str] = set()
        self._subs = [session.declare_subscriber(f"{PREFIX}/{t}", self._callback(t)) for t in topics]

    def _callback(self, topic: str) -> Any:
        def on_sample(sample: zenoh.Sample) -> None:
            with self._cond:
                self.samples[topic].append(json.loads(sample.payload.to_bytes()))
                self.encodings.add(str(sample.encoding))
                self._cond.notify_all()

        return on_sample

    def count(self, topic: str) -> int:
        with self._lock:
            return len(self.samples[topic])

    def wait_new(self, topic: str, after: int, timeout_s: float = 2.0) -> dict[str, Any] | None:
        """The first sample past index `after`, or None."""
        with self._cond:
            self._cond.wait_for(lambda: len(self.samples[topic]) > after, timeout_s)
            items = self.samples[topic]
            return items[after] if len(items) > after else None

    def wait_for(self, topic: str, accept: Any, timeout_s: float) -> dict[str, Any] | None:
        """The first sample (oldest first) that `accept` takes, waiting up to timeout_s."""
        def found() -> dict[str, Any] | None:
            return next((s for s in self.samples[topic] if accept(s)), None)

        with self._cond:
            self._cond.wait_for(lambda: found() is not None, timeout_s)
            return found()

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()


@pytest.fixture(scope="module")
def port() -> Iterator[int]:
    with th.server("--rate-hz", str(RATE_HZ), "--status-rate-hz", str(STATUS_RATE_HZ), prefix=PREFIX) as (_, p):
        yield p


@pytest.fixture(scope="module")
def session(port: int) -> Iterator[zenoh.Session]:
    with th.client(port) as s:
        yield s


@pytest.fixture
def feed(session: zenoh.Session) -> Iterator[Feed]:
    f = Feed(session)
    yield f
    f.close()


def query(session: zenoh.Session, cmd: str, payload: bytes | None) -> tuple[bool, dict[str, Any]]:
    """(ok, decoded reply) of one command; fails the test when no reply comes."""
    _SENT[0] += 1
    for reply in session.get(f"{PREFIX}/cmd/{cmd}", payload=payload, timeout=3.0):
        if reply.ok is not None:
            return True, json.loads(reply.ok.payload.to_bytes())
        assert reply.err is not None
        return False, json.loads(reply.err.payload.to_bytes())
    pytest.fail(f"no reply to cmd/{cmd}")


_SENT = [0]  # queries this module has sent to its server: the server's commands_handled must reach it


def status_after(
    session: zenoh.Session, feed: Feed, cmd: str, payload: bytes | None
) -> tuple[bool, dict[str, Any], dict[str, Any]]:
    """Send a command; return (ok, reply, the first status that accounts for it)."""
    ok, reply = query(session, cmd, payload)
    status = feed.wait_for("status", lambda s: s["counters"]["commands_handled"] >= _SENT[0], timeout_s=1.0)
    assert status is not None, f"no status within 1 s of cmd/{cmd} (periodic status is every 10 s)"
    return ok, reply, status


def test_pose_errors_and_wheels_arrive_at_the_telemetry_rate_with_strictly_increasing_seq(feed: Feed) -> None:
    time.sleep(1.0)
    expected_keys = {
        "pose": {"t", "seq", "x_m", "y_m", "theta_rad", "v_m_s", "omega_rad_s"},
        "errors": {"t", "seq", "along_track_m", "cross_track_m", "distance_m", "heading_rad",
                   "x_ref_m", "y_ref_m", "theta_ref_rad", "v_ref_m_s", "omega_ref_rad_s"},
        "wheels": {"t", "seq", "right", "left"},
    }
    for topic, keys in expected_keys.items():
        items = feed.samples[topic]
        # 1 s at 50 Hz = 50 samples; the fake loop runs at 100 Hz, so publishing every cycle would
        # give ~100. Generous bounds for a loaded machine: 20..75.
        assert 20 <= len(items) <= 75, (topic, len(items))
        seqs = [s["seq"] for s in items]
        assert all(b > a for a, b in itertools.pairwise(seqs)), seqs
        assert set(items[-1]) == keys
        # `t` is UNIX time: within a minute of this host's clock (same host).
        assert abs(items[-1]["t"] - time.time()) < 60.0
    assert set(feed.samples["wheels"][-1]["right"]) == {"cmd_rad_s", "rad_s", "angle_rad"}
    # The fake's right wheel command is 1.5 rad/s, its reference 0.1 m ahead along x.
    assert feed.samples["wheels"][-1]["right"]["cmd_rad_s"] == 1.5
    assert feed.encodings == {"application/json"}


@pytest.mark.parametrize(
    ("cmd", "payload", "counter", "state"),
    [
        ("trajectory", b'{"kind": "line", "end": [1.0, 0.0], "speed": 0.2}', "calls_start_trajectory", "TRACKING"),
        ("stop", None, "calls_stop", "IDLE"),
        ("stop", b"{}", "calls_stop", "IDLE"),
        ("pose", b'{"x_m": 1.0, "y_m": -2.0, "theta_rad": 0.5}', "calls_set_pose", None),
        ("config", None, "calls_running_config", None),
        ("estop", None, "calls_estop", "ESTOP"),
        ("reset", None, "calls_reset", "IDLE"),
    ],
)
def test_each_command_replies_ok_reaches_the_daemon_and_publishes_a_status(
    session: zenoh.Session, feed: Feed, cmd: str, payload: bytes | None, counter: str, state: str | None
) -> None:
    if cmd == "reset":  # the fake only resets from ESTOP/FAULT
        query(session, "estop", None)
    _, _, before = status_after(session, feed, "config", None)
    ok, reply, status = status_after(session, feed, cmd, payload)
    assert ok and reply["ok"] is True, reply
    assert status["counters"].get(counter, 0) == before["counters"].get(counter, 0) + 1
    if state is not None:
        assert status["state"] == state
    if cmd == "config":
        assert reply["config"]["robot"]["id"] == "fake"


def test_set_pose_moves_the_published_pose(session: zenoh.Session, feed: Feed) -> None:
    query(session, "stop", None)
    ok, _ = query(session, "pose", b'{"x_m": 3.0, "y_m": 4.0, "theta_rad": -1.0}')
    assert ok
    start = feed.count("pose")
    time.sleep(0.2)
    pose = feed.wait_new("pose", start + 2)
    assert pose is not None
    # Stopped (v = 0), so the pose stays exactly where it was set.
    assert (pose["x_m"], pose["y_m"], pose["theta_rad"]) == (3.0, 4.0, -1.0)


_BIG = b'{"kind": "line", "end": [1, 0], "speed": 0.1, "pad": "' + b"x" * (1 << 20) + b'"}'
_MANY_POINTS = json.dumps({"kind": "waypoints", "points": [[i, 0] for i in range(10_001)], "speed": 0.1}).encode()


@pytest.mark.parametrize(
    ("cmd", "payload", "reason"),
    [
        ("trajectory", _BIG, "more than the limit"),
        ("trajectory", b"{kind: line}", "not valid JSON"),
        ("trajectory", b'["line"]', "expected a JSON object"),
        ("trajectory", b'{"kind": "spiral"}', "kind"),
        ("trajectory", b'{"kind": "line", "end": [NaN, 0], "speed": 0.1}', "not valid JSON"),
        ("trajectory", b'{"kind": "line", "end": [1e400, 0], "speed": 0.1}', "out of range"),
        ("trajectory", _MANY_POINTS, "10000 waypoints"),  # the daemon's check (CommandError)
        ("trajectory", b'{"kind": "line", "end": [1, 0], "speed": 99.0}', "speed"),  # daemon's limit
        ("trajectory", None, "empty"),
        ("pose", b'{"x_m": 1.0, "y_m": 2.0}', "theta_rad"),
        ("pose", b'{"x_m": 1.0, "y_m": 2.0, "theta_rad": 0.0, "z_m": 0.0}', "z_m"),
        ("pose", b'{"x_m": "1", "y_m": 2.0, "theta_rad": 0.0}', "Expected `float`"),
        ("pose", b'{"x_m": Infinity, "y_m": 2.0, "theta_rad": 0.0}', "not valid JSON"),
        ("pose", b'{"x_m": 1e300, "y_m": 2.0, "theta_rad": 0.0}', "<= 1000000.0"),
        ("stop", b'{"now": true}', "now"),
        ("reset", b"not json", "not valid JSON"),
        ("reset", None, "nothing to reset"),  # the daemon refuses: counted the same way
        ("config", b"[]", "Expected `object`"),
    ],
)
def test_a_bad_command_is_rejected_with_a_reason_counted_and_changes_nothing(
    session: zenoh.Session, feed: Feed, cmd: str, payload: bytes | None, reason: str
) -> None:
    query(session, "stop", None)  # known state IDLE
    _, _, before = status_after(session, feed, "stop", None)
    ok, reply, after = status_after(session, feed, cmd, payload)
    assert not ok and reply["ok"] is False
    assert reason in reply["error"], reply["error"]
    assert after["counters"]["rejected_commands"] == before["counters"]["rejected_commands"] + 1
    # Nothing reached the daemon: every calls_* counter and the state are as before.
    calls = {k: v for k, v in after["counters"].items() if k.startswith("calls_")}
    assert calls == {k: v for k, v in before["counters"].items() if k.startswith("calls_")}
    assert after["state"] == before["state"] == "IDLE"


def test_estop_acts_even_when_its_payload_is_malformed(session: zenoh.Session, feed: Feed) -> None:
    # Refusing an e-stop for a typo would leave the robot moving: the payload is ignored.
    ok, reply, status = status_after(session, feed, "estop", b"{garbage")
    assert ok and reply["state"] == "ESTOP"
    assert status["state"] == "ESTOP"
    query(session, "reset", None)


def test_cmd_vel_reaches_the_daemon_and_a_bad_one_is_counted(session: zenoh.Session, feed: Feed) -> None:
    _, _, before = status_after(session, feed, "stop", None)
    n_calls = before["counters"].get("calls_cmd_vel", 0)
    session.put(f"{PREFIX}/cmd_vel", b'{"v_m_s": 0.5, "omega_rad_s": 0.0}')
    for bad in (b'{"v_m_s": NaN, "omega_rad_s": 0}', b'{"v_m_s": 0.5}', b'{"v_m_s": 0.5, "omega_rad_s": 0, "x": 1}'):
        session.put(f"{PREFIX}/cmd_vel", bad)
    time.sleep(0.3)
    _, _, after = status_after(session, feed, "config", None)
    assert after["counters"]["calls_cmd_vel"] == n_calls + 1  # the good one only
    assert after["counters"]["rejected_commands"] == before["counters"]["rejected_commands"] + 3
    start = feed.count("pose")
    pose = feed.wait_new("pose", start + 1)
    assert pose is not None and pose["v_m_s"] == 0.5
    query(session, "stop", None)


def test_liveliness_token_appears_on_start_and_vanishes_within_2_s_of_sigterm() -> None:
    port = th.free_port()
    events: list[tuple[float, zenoh.SampleKind]] = []
    listener = open_session(th.peer_mapping(port), None)  # the server dials in to this peer
    try:
        sub = listener.liveliness().declare_subscriber(
            "wmr/alive-test/alive", lambda s: events.append((time.monotonic(), s.kind))
        )
        proc = th.spawn("serve", "--port", str(port), "--dial", "--prefix", "wmr/alive-test")
        try:
            th.wait_ready(proc)
            ready_s = time.monotonic()
            deadline_s = ready_s + 2.0
            while not events and time.monotonic() < deadline_s:
                time.sleep(0.01)
            assert events and events[0][1] == zenoh.SampleKind.PUT, "token not seen within 2 s of start"
            term_s = time.monotonic()
            assert th.stop_process(proc) == 0
            while len(events) < 2 and time.monotonic() < term_s + 2.0:
                time.sleep(0.01)
            assert len(events) == 2 and events[1][1] == zenoh.SampleKind.DELETE
            assert events[1][0] - term_s < 2.0
        finally:
            th.stop_process(proc)
            sub.undeclare()
    finally:
        close_session(listener)



WAIT_BEFORE_DROP = "transport/link/tx/queue/congestion_control/drop/wait_before_drop"


def test_the_daemons_session_waits_at_most_100_us_for_a_full_queue_unless_the_config_says_otherwise(
    tmp_path: Path,
) -> None:
    # The control thread makes the puts: zenoh's own 1 ms per put toward a stalled link is too long.
    from wmr_drive.telemetry.session import DAEMON_DEFAULTS, load_config

    def wait_us(config: zenoh.Config) -> int:
        return int(json.loads(config.get_json(WAIT_BEFORE_DROP)))

    assert wait_us(zenoh.Config()) == 1000  # zenoh's default, which the daemon replaces
    daemons = load_config({"mode": "peer"}, None, defaults=DAEMON_DEFAULTS)
    assert wait_us(daemons) == 100
    fragments_key = WAIT_BEFORE_DROP.replace("wait_before_drop", "max_wait_before_drop_fragments")
    assert json.loads(daemons.get_json(fragments_key)) == 1000
    assert wait_us(load_config({"mode": "peer"}, None)) == 1000  # other programs: zenoh's own
    assert wait_us(load_config({WAIT_BEFORE_DROP: 500}, None, defaults=DAEMON_DEFAULTS)) == 500
    section = {"drop": {"wait_before_drop": 300, "max_wait_before_drop_fragments": 50000}}
    assert wait_us(load_config({"transport/link/tx/queue/congestion_control": section}, None,
                               defaults=DAEMON_DEFAULTS)) == 300  # a whole section replaces it too
    plain, own = tmp_path / "plain.json5", tmp_path / "own.json5"
    plain.write_text('{mode: "peer"}')
    own.write_text('{mode: "peer", transport: {link: {tx: {queue: {congestion_control: '
                   '{drop: {wait_before_drop: 2000}}}}}}}')
    assert wait_us(load_config(None, plain, defaults=DAEMON_DEFAULTS)) == 100
    assert wait_us(load_config(None, own, defaults=DAEMON_DEFAULTS)) == 2000
