"""ROS 2 over Zenoh across processes: a TelemetryServer + FakeDaemon child, this process as the ROS side.

Every CDR message is decoded with rosbags (not our decoder) and compared with the JSON telemetry
of the same control cycle (matched on the time stamp). cmd_vel payloads are serialized by
rosbags and must reach `DaemonCommands.cmd_vel` (the fake counts the calls and drives its pose
with them); broken ones must be refused and counted in `rejected_commands`.
"""

from __future__ import annotations

import json
import math
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("rosbags")

import zenoh
from rosbags.typesys import Stores, get_typestore

from wmr_drive.telemetry import ros2
from wmr_drive.telemetry import ros2_keys as keys
from wmr_drive.telemetry.ros2 import stamp_of
from wmr_drive.telemetry.server import TelemetryServer
from wmr_drive.telemetry.session import close_session, open_session

sys.path.insert(0, str(Path(__file__).resolve().parent))
import itertools

import telemetry_helpers as th

STORE = get_typestore(Stores.ROS2_JAZZY)
PREFIX = "wmr/fake"


class Tap:
    """Every sample on some keys: (payload, attachment) in arrival order, per key expression."""

    def __init__(self, session: zenoh.Session, key_exprs: dict[str, str]) -> None:
        self._cond = threading.Condition()
        self.got: dict[str, list[tuple[bytes, bytes | None]]] = {name: [] for name in key_exprs}
        self.keys: dict[str, set[str]] = {name: set() for name in key_exprs}
        self._subs = [session.declare_subscriber(k, self._cb(name)) for name, k in key_exprs.items()]

    def _cb(self, name: str) -> Callable[[zenoh.Sample], None]:
        def on_sample(sample: zenoh.Sample) -> None:
            att = sample.attachment
            with self._cond:
                self.got[name].append((sample.payload.to_bytes(), att.to_bytes() if att is not None else None))
                self.keys[name].add(str(sample.key_expr))
                self._cond.notify_all()
        return on_sample

    def wait(self, accept: Callable[[], bool], timeout_s: float = 5.0) -> bool:
        with self._cond:
            return self._cond.wait_for(accept, timeout_s)

    def status(self) -> dict[str, Any]:
        with self._cond:
            return json.loads(self.got["status"][-1][0]) if self.got["status"] else {}

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()


def _twist(v: float, w: float) -> Any:
    vec = STORE.types["geometry_msgs/msg/Vector3"]
    return STORE.types[ros2.TWIST](linear=vec(x=v, y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=w))


def _twist_cdr(v: float, w: float) -> bytes:
    return bytes(STORE.serialize_cdr(_twist(v, w), ros2.TWIST))


def _twist_stamped_cdr(v: float, w: float) -> bytes:
    header = STORE.types["std_msgs/msg/Header"](
        stamp=STORE.types["builtin_interfaces/msg/Time"](sec=int(time.time()), nanosec=0), frame_id="base_link")
    return bytes(STORE.serialize_cdr(STORE.types[ros2.TWIST_STAMPED](header=header, twist=_twist(v, w)),
                                     ros2.TWIST_STAMPED))


def _counter(tap: Tap, name: str) -> int:
    return int(tap.status().get("counters", {}).get(name, 0))


def _check_cycle(pose: dict[str, Any], wheels: dict[str, Any], odom: Any, tf: Any, joints: Any) -> None:
    sec, nsec = stamp_of(pose["t"])
    for header in (odom.header, tf.transforms[0].header, joints.header):
        assert (header.stamp.sec, header.stamp.nanosec) == (sec, nsec)
    assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")
    p, q = odom.pose.pose.position, odom.pose.pose.orientation
    assert (p.x, p.y, p.z) == (pose["x_m"], pose["y_m"], 0.0)
    assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, math.sin(pose["theta_rad"] / 2), math.cos(pose["theta_rad"] / 2))
    tw = odom.twist.twist
    assert (tw.linear.x, tw.linear.y, tw.linear.z) == (pose["v_m_s"], 0.0, 0.0)
    assert (tw.angular.x, tw.angular.y, tw.angular.z) == (0.0, 0.0, pose["omega_rad_s"])
    assert odom.pose.covariance[0] == 1e-3 and odom.twist.covariance[35] == 1e-2
    t = tf.transforms[0]
    assert len(tf.transforms) == 1 and (t.header.frame_id, t.child_frame_id) == ("odom", "base_link")
    assert (t.transform.translation.x, t.transform.translation.y) == (pose["x_m"], pose["y_m"])
    assert (t.transform.rotation.z, t.transform.rotation.w) == (q.z, q.w)
    assert list(joints.name) == ["right_wheel_joint", "left_wheel_joint"]
    assert list(joints.position) == [wheels["right"]["angle_rad"], wheels["left"]["angle_rad"]]
    assert list(joints.velocity) == [wheels["right"]["rad_s"], wheels["left"]["rad_s"]]
    assert len(joints.effort) == 0


def _by_stamp(items: list[tuple[bytes, bytes | None]], type_name: str) -> dict[tuple[int, int], Any]:
    out = {}
    for data, _ in items:
        msg = STORE.deserialize_cdr(data, type_name)
        header = msg.transforms[0].header if type_name == ros2.TF_MESSAGE else msg.header
        out[(header.stamp.sec, header.stamp.nanosec)] = msg
    return out


def test_bridge_layout_messages_match_the_json_telemetry_and_a_twist_drives_the_daemon() -> None:
    with th.server("--ros2", prefix=PREFIX) as (_, port), th.client(port) as s:
        tap = Tap(s, {"pose": f"{PREFIX}/pose", "wheels": f"{PREFIX}/wheels", "status": f"{PREFIX}/status",
                      "odom": "odom", "tf": "tf", "joints": "joint_states"})
        try:
            assert tap.wait(lambda: len(tap.got["odom"]) >= 3 and bool(tap.got["status"]))
            publisher = s.declare_publisher("cmd_vel")
            for _ in range(5):  # a stream, as Nav2 sends it
                publisher.put(_twist_cdr(0.5, 0.25))
                time.sleep(0.02)
            assert tap.wait(lambda: _counter(tap, "calls_cmd_vel") >= 5)
            start = len(tap.got["pose"])
            assert tap.wait(lambda: len(tap.got["pose"]) >= start + 15)
            time.sleep(0.2)  # the ROS messages of the last JSON cycles arrive too
            publisher.undeclare()
        finally:
            tap.close()
    assert tap.keys["odom"] == {"odom"} and tap.keys["tf"] == {"tf"} and tap.keys["joints"] == {"joint_states"}
    odom, tf = _by_stamp(tap.got["odom"], ros2.ODOMETRY), _by_stamp(tap.got["tf"], ros2.TF_MESSAGE)
    joints = _by_stamp(tap.got["joints"], ros2.JOINT_STATE)
    wheels = {json.loads(d)["t"]: json.loads(d) for d, _ in tap.got["wheels"]}
    checked = moving = 0
    for data, _ in tap.got["pose"]:
        pose = json.loads(data)
        stamp = stamp_of(pose["t"])
        if stamp in odom and stamp in tf and stamp in joints and pose["t"] in wheels:
            _check_cycle(pose, wheels[pose["t"]], odom[stamp], tf[stamp], joints[stamp])
            checked += 1
            moving += pose["v_m_s"] == 0.5 and pose["omega_rad_s"] == 0.25
    assert checked >= 15, checked  # every cycle on both sides; a few lost at start and end
    assert moving >= 10, moving  # the Twist's v and omega reached the daemon and came back in /odom


def test_broken_and_wrongly_typed_cmd_vel_is_rejected_and_counted() -> None:
    with th.server("--ros2", "--ros2-cmd-vel-type", "twist", "--status-rate-hz", "20", prefix=PREFIX) as (_, port), \
            th.client(port) as s:
        tap = Tap(s, {"status": f"{PREFIX}/status"})
        try:
            assert tap.wait(lambda: bool(tap.got["status"]))
            publisher = s.declare_publisher("cmd_vel")
            bad = [b"", b"\x00\x01\x00\x00", _twist_cdr(0.5, 0.0)[:-4], b"\x00\x07\x00\x00" + bytes(48),
                   _twist_cdr(math.nan, 0.0), _twist_stamped_cdr(0.5, 0.0)]  # stamped: not the configured type
            for payload in bad:
                publisher.put(payload)
            assert tap.wait(lambda: _counter(tap, "rejected_commands") >= len(bad))
            publisher.put(_twist_cdr(0.1, 0.0))  # a good one still gets through afterwards
            assert tap.wait(lambda: _counter(tap, "calls_cmd_vel") == 1)
            publisher.undeclare()
        finally:
            tap.close()
    assert _counter(tap, "rejected_commands") == len(bad)


def test_rmw_zenoh_layout_keys_attachments_graph_tokens_and_cmd_vel() -> None:
    settings = keys.Ros2Settings(key_layout="rmw_zenoh")
    odom_key = keys.topic_key(settings, "odom", ros2.ODOMETRY)
    assert odom_key.startswith("0/odom/nav_msgs::msg::dds_::Odometry_/RIHS01_")
    with th.server("--ros2", "--ros2-layout", "rmw_zenoh", prefix=PREFIX) as (_, port), th.client(port) as s:
        tap = Tap(s, {"status": f"{PREFIX}/status", "odom": odom_key,
                      "tf": keys.topic_key(settings, "tf", ros2.TF_MESSAGE),
                      "joints": keys.topic_key(settings, "joint_states", ros2.JOINT_STATE),
                      "bridge_odom": "odom"})
        try:
            assert tap.wait(lambda: len(tap.got["odom"]) >= 5 and len(tap.got["tf"]) >= 5)
            tokens = {str(reply.ok.key_expr) for reply in s.liveliness().get("@ros2_lv/0/**", timeout=3.0)
                      if reply.ok is not None}
            stamped_key = keys.topic_key(settings, "cmd_vel", ros2.TWIST_STAMPED)
            twist_key = keys.topic_key(settings, "cmd_vel", ros2.TWIST)
            gid = bytes(range(16))
            for seq, (key, payload) in enumerate([(twist_key, _twist_cdr(0.3, 0.0)),
                                                  (stamped_key, _twist_stamped_cdr(0.2, -0.1))], start=1):
                s.put(key, payload, attachment=keys.attachment(seq, time.time_ns(), gid))
                assert tap.wait(lambda n=seq: _counter(tap, "calls_cmd_vel") == n)  # type: ignore[misc]
        finally:
            tap.close()
    assert not tap.got["bridge_odom"]  # nothing on the other layout's keys
    zid = next(iter(tokens)).split("/")[2]
    expected = {keys.node_token(settings, zid)}
    for eid, (topic, type_name) in enumerate([("odom", ros2.ODOMETRY), ("tf", ros2.TF_MESSAGE),
                                              ("joint_states", ros2.JOINT_STATE)], start=1):
        expected.add(keys.endpoint_token(settings, zid, eid, True, topic, type_name))
    for eid, type_name in ((4, ros2.TWIST), (5, ros2.TWIST_STAMPED)):
        expected.add(keys.endpoint_token(settings, zid, eid, False, "cmd_vel", type_name))
    assert tokens == expected
    for name, type_name in (("odom", ros2.ODOMETRY), ("tf", ros2.TF_MESSAGE), ("joints", ros2.JOINT_STATE)):
        seqs, gids = [], set()
        for data, att in tap.got[name]:
            assert att is not None, f"{name}: rmw_zenoh drops samples without an attachment"
            seq, stamp_ns, sample_gid = keys.parse_attachment(att)
            msg = STORE.deserialize_cdr(data, type_name)
            header = msg.transforms[0].header if name == "tf" else msg.header
            assert stamp_ns == header.stamp.sec * 1_000_000_000 + header.stamp.nanosec
            seqs.append(seq)
            gids.add(sample_gid)
        # Per publisher, +1 per put: strictly increasing (a put dropped under congestion leaves a gap,
        # which rmw_zenoh reports as a lost message).
        assert all(b > a for a, b in itertools.pairwise(seqs)) and len(seqs) >= 5, (name, seqs)
        assert len(gids) == 1, name


def test_a_ros_cmd_vel_key_equal_to_the_json_one_is_refused() -> None:
    session = open_session(th.peer_mapping(th.free_port()), None)
    daemon = th.FakeDaemon()
    try:
        with pytest.raises(ValueError, match="JSON cmd_vel key"):
            TelemetryServer(daemon, session, "robot1", 50.0, 2.0, ros2=keys.Ros2Settings(prefix="robot1"))
        TelemetryServer(daemon, session, "robot1", 50.0, 2.0, ros2=keys.Ros2Settings(prefix="robot1", cmd_vel=False))
    finally:
        close_session(session)
