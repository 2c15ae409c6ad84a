"""The daemon's ROS 2 messages against rosbags' CDR (an implementation independent of ours).

Every outgoing message is decoded by rosbags' typestore and checked field by field; incoming
Twist and TwistStamped are serialized by rosbags (both byte orders) and decoded by ours; broken
payloads must be refused with a reason.
"""

from __future__ import annotations

import math
import re
import struct

import numpy as np
import pytest

pytest.importorskip("rosbags")

from rosbags.typesys import Stores, get_typestore

from wmr_drive.runtime.api import CycleSample
from wmr_drive.telemetry import ros2
from wmr_drive.telemetry import ros2_keys as keys
from wmr_drive.telemetry.cdr import CdrError, CdrReader

STORE = get_typestore(Stores.ROS2_JAZZY)
SAMPLE = CycleSample(
    seq=42, t_s=12.0, wall_time_s=1_700_000_123.125, x_m=1.5, y_m=-2.25, theta_rad=2.5, v_m_s=0.375,
    omega_rad_s=-0.5, x_ref_m=1.6, y_ref_m=-2.2, theta_ref_rad=2.4, right_cmd_rad_s=3.0, right_rad_s=2.9,
    right_angle_rad=123.0, left_cmd_rad_s=4.0, left_rad_s=3.9, left_angle_rad=-45.5, state="TRACKING",
)
OPTS = ros2.MessageOptions(odom_frame="world_odom", base_frame="robot_base", joint_names=("wheel_r", "wheel_l"),
                           pose_variance=(0.01, 0.02, 0.03), twist_variance=(0.04, 0.05))
C = ros2.CONSTRAINED_VARIANCE


def _ser(msg: object, type_name: str, little_endian: bool = True) -> bytes:
    return bytes(STORE.serialize_cdr(msg, type_name, little_endian=little_endian))


def _check_stamp(header: object) -> None:
    assert header.stamp.sec == 1_700_000_123  # type: ignore[attr-defined]
    assert header.stamp.nanosec == 125_000_000  # type: ignore[attr-defined]


def _diag(values: tuple[float, ...]) -> np.ndarray:
    return np.diag(np.array(values)).reshape(36)


@pytest.mark.parametrize("opts", [OPTS, None], ids=["configured", "defaults"])
def test_odometry_decodes_field_by_field(opts: ros2.MessageOptions | None) -> None:
    o = opts or ros2.MessageOptions()
    msg = STORE.deserialize_cdr(ros2.encode_odometry(SAMPLE, opts), ros2.ODOMETRY)
    _check_stamp(msg.header)
    assert msg.header.frame_id == o.odom_frame and msg.child_frame_id == o.base_frame
    p = msg.pose.pose
    assert (p.position.x, p.position.y, p.position.z) == (1.5, -2.25, 0.0)
    q = p.orientation
    assert (q.x, q.y) == (0.0, 0.0)
    assert q.z == pytest.approx(math.sin(1.25), abs=1e-15) and q.w == pytest.approx(math.cos(1.25), abs=1e-15)
    assert 2 * math.atan2(q.z, q.w) == pytest.approx(2.5, abs=1e-12)
    vx, vy, vyaw = o.pose_variance
    np.testing.assert_array_equal(msg.pose.covariance, _diag((vx, vy, C, C, C, vyaw)))
    t = msg.twist.twist
    assert (t.linear.x, t.linear.y, t.linear.z) == (0.375, 0.0, 0.0)
    assert (t.angular.x, t.angular.y, t.angular.z) == (0.0, 0.0, -0.5)
    vv, vw = o.twist_variance
    np.testing.assert_array_equal(msg.twist.covariance, _diag((vv, C, C, C, C, vw)))


def test_tf_message_holds_one_transform_odom_to_base() -> None:
    msg = STORE.deserialize_cdr(ros2.encode_tf(SAMPLE, OPTS), ros2.TF_MESSAGE)
    assert len(msg.transforms) == 1
    tf = msg.transforms[0]
    _check_stamp(tf.header)
    assert (tf.header.frame_id, tf.child_frame_id) == ("world_odom", "robot_base")
    tr, rot = tf.transform.translation, tf.transform.rotation
    assert (tr.x, tr.y, tr.z) == (1.5, -2.25, 0.0)
    assert (rot.x, rot.y, rot.z, rot.w) == (0.0, 0.0, math.sin(1.25), math.cos(1.25))


def test_joint_state_names_both_wheels_with_measured_angle_and_speed_and_no_effort() -> None:
    msg = STORE.deserialize_cdr(ros2.encode_joint_state(SAMPLE, OPTS), ros2.JOINT_STATE)
    _check_stamp(msg.header)
    assert msg.header.frame_id == ""
    assert list(msg.name) == ["wheel_r", "wheel_l"]
    assert list(msg.position) == [123.0, -45.5]
    assert list(msg.velocity) == [2.9, 3.9]
    assert len(msg.effort) == 0


@pytest.mark.parametrize("encode", [ros2.encode_odometry, ros2.encode_tf, ros2.encode_joint_state])
def test_our_bytes_are_exactly_what_rosbags_serializes(encode: object) -> None:
    """Not just decodable: byte-identical (alignment and padding included) to rosbags' own output."""
    type_name = {ros2.encode_odometry: ros2.ODOMETRY, ros2.encode_tf: ros2.TF_MESSAGE,
                 ros2.encode_joint_state: ros2.JOINT_STATE}[encode]  # type: ignore[index]
    data = encode(SAMPLE, OPTS)  # type: ignore[operator]
    assert _ser(STORE.deserialize_cdr(data, type_name), type_name) == data


def _twist(lx: float, az: float, ly: float = 0.0) -> object:
    vec = STORE.types["geometry_msgs/msg/Vector3"]
    return STORE.types[ros2.TWIST](linear=vec(x=lx, y=ly, z=0.0), angular=vec(x=0.0, y=0.0, z=az))


def _twist_stamped(lx: float, az: float, frame_id: str = "base_link", nanosec: int = 5) -> object:
    header = STORE.types["std_msgs/msg/Header"](
        stamp=STORE.types["builtin_interfaces/msg/Time"](sec=7, nanosec=nanosec), frame_id=frame_id)
    return STORE.types[ros2.TWIST_STAMPED](header=header, twist=_twist(lx, az))


@pytest.mark.parametrize("little_endian", [True, False], ids=["LE", "BE"])
def test_twist_and_twist_stamped_from_rosbags_decode_in_both_byte_orders(little_endian: bool) -> None:
    twist = _ser(_twist(0.25, -0.75, ly=0.5), ros2.TWIST, little_endian=little_endian)
    stamped = _ser(_twist_stamped(-0.125, 1.5), ros2.TWIST_STAMPED, little_endian=little_endian)
    assert ros2.decode_twist(twist) == (0.25, -0.75)  # linear.y cannot be driven: ignored
    assert ros2.decode_twist_stamped(stamped) == (-0.125, 1.5)
    assert ros2.decode_cmd_vel(twist, "auto") == (0.25, -0.75)
    assert ros2.decode_cmd_vel(stamped, "auto") == (-0.125, 1.5)
    empty_frame = _ser(_twist_stamped(0.5, 0.0, frame_id=""), ros2.TWIST_STAMPED,
                                      little_endian=little_endian)
    assert ros2.decode_cmd_vel(empty_frame, "auto") == (0.5, 0.0)


def _broken_payloads() -> dict[str, tuple[bytes, ros2.CmdVelType, str]]:
    twist = _ser(_twist(0.25, 0.5), ros2.TWIST)
    stamped = _ser(_twist_stamped(0.25, 0.5), ros2.TWIST_STAMPED)
    nan = bytearray(twist)
    struct.pack_into("<d", nan, 4, math.nan)
    inf = bytearray(twist)
    struct.pack_into("<d", inf, 4 + 40, math.inf)
    fast = bytearray(twist)
    struct.pack_into("<d", fast, 4, 2.0e3)
    no_nul = bytearray(stamped)
    no_nul[4 + 8 + 4 + 9] = ord("x")  # the NUL after "base_link"
    bad_utf8 = bytearray(stamped)
    bad_utf8[4 + 12] = 0xFF
    return {
        "empty": (b"", "auto", "shorter than the CDR header"),
        "header only": (twist[:4], "twist", "field needs 52"),
        "truncated twist": (twist[:-8], "twist", "field needs 52"),
        "XCDR2 header": (b"\x00\x07\x00\x00" + twist[4:], "twist", "unsupported CDR encapsulation"),
        "trailing bytes": (twist + b"\0" * 8, "twist", "after the last field"),
        "NaN": (bytes(nan), "twist", "non-finite"),
        "infinity": (bytes(inf), "auto", "non-finite"),
        "beyond 1e3 m/s": (bytes(fast), "twist", "beyond"),
        "stamped as twist": (stamped, "twist", "after the last field"),
        "twist as stamped": (twist, "twist_stamped", "nanosec"),
        "string without NUL": (bytes(no_nul), "twist_stamped", "NUL"),
        "string not UTF-8": (bytes(bad_utf8), "twist_stamped", "UTF-8"),
        "nanosec 1e9": (_ser(_twist_stamped(0.1, 0.0, nanosec=1_000_000_000), ros2.TWIST_STAMPED),
                        "twist_stamped", "nanosec"),
        "frame id of 300 chars": (_ser(_twist_stamped(0.1, 0.0, frame_id="f" * 300),
                                                      ros2.TWIST_STAMPED), "auto", "string length 301"),
        "string length past the end": (stamped[:12] + b"\xff\x00\x00\x00" + stamped[16:], "twist_stamped",
                                       "runs past the end"),
    }


@pytest.mark.parametrize("case", list(_broken_payloads()))
def test_broken_cmd_vel_payloads_are_refused_with_a_reason(case: str) -> None:
    payload, kind, reason = _broken_payloads()[case]
    with pytest.raises(CdrError, match=re.escape(reason)):
        ros2.decode_cmd_vel(payload, kind)


def test_the_reader_takes_up_to_three_padding_bytes_after_the_last_field() -> None:
    twist = _ser(_twist(0.25, 0.5), ros2.TWIST)
    assert ros2.decode_twist(twist + b"\0\0\0") == (0.25, 0.5)
    reader = CdrReader(b"\x00\x01\x00\x00" + struct.pack("<i", -3))
    assert reader.int32() == -3
    reader.finish()


@pytest.mark.parametrize("store", ["ROS2_JAZZY", "ROS2_KILTED"])
def test_type_hashes_and_dds_names_are_rosidl_s(store: str) -> None:
    typestore = get_typestore(getattr(Stores, store))
    for type_name, (dds_name, type_hash) in keys.TYPES.items():
        assert typestore.hash_rihs01(type_name) == type_hash, type_name
        package, _, name = type_name.split("/")
        assert dds_name == f"{package}::msg::dds_::{name}_"


def test_bridge_keys_are_the_ros_names_without_leading_slash() -> None:
    s = keys.Ros2Settings()
    assert keys.topic_key(s, "odom", ros2.ODOMETRY) == "odom"
    assert keys.cmd_vel_subscriptions(s) == [("cmd_vel", "auto")]
    ns = keys.Ros2Settings(prefix="/robot1/", cmd_vel_type="twist")
    assert keys.topic_key(ns, "joint_states", ros2.JOINT_STATE) == "robot1/joint_states"
    assert keys.cmd_vel_subscriptions(ns) == [("robot1/cmd_vel", "twist")]
    assert ros2.odom_key("robot1") == "robot1/odom"


def test_rmw_zenoh_keys_carry_domain_type_and_hash() -> None:
    s = keys.Ros2Settings(prefix="robot1", key_layout="rmw_zenoh", domain_id=3)
    dds, rihs = keys.TYPES[ros2.ODOMETRY]
    assert keys.topic_key(s, "odom", ros2.ODOMETRY) == f"3/robot1/odom/{dds}/{rihs}"
    assert keys.cmd_vel_subscriptions(s) == [
        ("3/robot1/cmd_vel/geometry_msgs::msg::dds_::Twist_/*", "twist"),
        ("3/robot1/cmd_vel/geometry_msgs::msg::dds_::TwistStamped_/*", "twist_stamped"),
    ]
    only = keys.Ros2Settings(key_layout="rmw_zenoh", cmd_vel_type="twist_stamped")
    assert [k for k, _ in keys.cmd_vel_subscriptions(only)] == [
        "0/cmd_vel/geometry_msgs::msg::dds_::TwistStamped_/*"]


def test_rmw_zenoh_liveliness_tokens_follow_its_design_document() -> None:
    """Format of rmw_zenoh's docs/design.md: @ros2_lv/<domain>/<zid>/<nid>/<eid>/<kind>/<enclave>/<ns>/<node>..."""
    zid = "aac3178e146ba6f1fc6e6a4085e77f21"
    plain = keys.Ros2Settings(key_layout="rmw_zenoh")
    assert keys.node_token(plain, zid) == f"@ros2_lv/0/{zid}/0/0/NN/%/%/wmr_drive"
    dds, rihs = keys.TYPES[ros2.TWIST]
    assert keys.endpoint_token(plain, zid, 4, False, "cmd_vel", ros2.TWIST) == (
        f"@ros2_lv/0/{zid}/0/4/MS/%/%/wmr_drive/%cmd_vel/{dds}/{rihs}/::,10:,:,:,,")
    ns = keys.Ros2Settings(prefix="robot1", key_layout="rmw_zenoh", domain_id=2)
    dds, rihs = keys.TYPES[ros2.ODOMETRY]
    assert keys.endpoint_token(ns, zid, 1, True, "odom", ros2.ODOMETRY) == (
        f"@ros2_lv/2/{zid}/0/1/MP/%/%robot1/wmr_drive/%robot1%odom/{dds}/{rihs}/::,10:,:,:,,")


def test_attachment_is_seq_time_and_gid_little_endian() -> None:
    gid = bytes(range(16))
    data = keys.attachment(7, 1_700_000_000_123_456_789, gid)
    assert data == struct.pack("<qq", 7, 1_700_000_000_123_456_789) + b"\x10" + gid
    assert keys.parse_attachment(data) == (7, 1_700_000_000_123_456_789, gid)
    with pytest.raises(ValueError):
        keys.parse_attachment(data[:-1])
    assert keys.gid_of("a") != keys.gid_of("b") and len(keys.gid_of("a")) == 16
