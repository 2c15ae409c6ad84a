"""nav_msgs/msg/Odometry in CDR: our bytes against a serializer written here with struct."""

from __future__ import annotations

import math
import struct
import sys
import threading
from pathlib import Path

from wmr_drive.runtime.api import CycleSample
from wmr_drive.telemetry.ros2 import CONSTRAINED_VARIANCE, encode_odometry, odom_key, stamp_of

sys.path.insert(0, str(Path(__file__).resolve().parent))
import telemetry_helpers as th


class _Cdr:
    """XCDR1 little endian: each primitive aligned to its size, offsets counted after the 4-byte header."""

    def __init__(self) -> None:
        self.body = bytearray()

    def _align(self, n: int) -> None:
        self.body += b"\0" * (-len(self.body) % n)

    def prim(self, fmt: str, value: float | int) -> None:
        size = struct.calcsize(fmt)
        self._align(size)
        self.body += struct.pack("<" + fmt, value)

    def string(self, text: str) -> None:
        data = text.encode() + b"\0"  # length counts the terminating NUL
        self.prim("I", len(data))
        self.body += data

    def bytes(self) -> bytes:
        return b"\x00\x01\x00\x00" + bytes(self.body)  # CDR_LE encapsulation, options 0


def _covariance(diagonal: tuple[float, ...]) -> list[float]:
    return [diagonal[i // 6] if i // 6 == i % 6 else 0.0 for i in range(36)]


def _reference_odometry(sec: int, nanosec: int, x: float, y: float, th_rad: float, v: float, w: float) -> bytes:
    c = _Cdr()
    c.prim("i", sec)
    c.prim("I", nanosec)
    c.string("odom")
    c.string("base_link")
    for value in (x, y, 0.0, 0.0, 0.0, math.sin(th_rad / 2), math.cos(th_rad / 2)):  # position, quaternion
        c.prim("d", value)
    k = CONSTRAINED_VARIANCE
    for value in _covariance((1e-3, 1e-3, k, k, k, 1e-2)):  # the defaults: x, y, yaw estimated
        c.prim("d", value)
    for value in (v, 0.0, 0.0, 0.0, 0.0, w):  # twist.linear, twist.angular
        c.prim("d", value)
    for value in _covariance((1e-3, k, k, k, k, 1e-2)):  # v and omega estimated
        c.prim("d", value)
    return c.bytes()


def test_odometry_bytes_equal_an_independent_xcdr1_little_endian_encoding() -> None:
    sample = CycleSample(seq=7, wall_time_s=1_700_000_000.25, x_m=1.5, y_m=-2.0, theta_rad=0.75,
                         v_m_s=0.3, omega_rad_s=-0.1)
    data = encode_odometry(sample)
    assert data == _reference_odometry(1_700_000_000, 250_000_000, 1.5, -2.0, 0.75, 0.3, -0.1)
    # Size by hand: header 4; stamp 8; "odom\0" len+5 = 9 -> 17, pad 3 -> 20; "base_link\0" 4+10
    # -> 34, pad 6 -> 40; pose 7 doubles 56 -> 96; covariance 288 -> 384; twist 48 -> 432;
    # covariance 288 -> 720; plus the header: 724.
    assert len(data) == 724
    assert data[:4] == bytes([0x00, 0x01, 0x00, 0x00])


def test_stamp_splits_unix_time_into_seconds_and_nanoseconds() -> None:
    assert stamp_of(1.5) == (1, 500_000_000)
    # 1_700_000_000.25 is exact in binary; scaling it by 1e9 first would be off by ~256 ns.
    assert stamp_of(1_700_000_000.25) == (1_700_000_000, 250_000_000)
    assert stamp_of(1_700_000_000.999_999_999_9) == (1_700_000_001, 0)  # rounds to whole ns, carries


def test_odom_key_follows_zenoh_bridge_ros2dds_naming() -> None:
    assert odom_key("") == "odom"
    assert odom_key("robot1") == "robot1/odom"
    assert odom_key("/robot1/") == "robot1/odom"


def test_the_server_publishes_cdr_odometry_on_the_namespaced_odom_key() -> None:
    got: list[bytes] = []
    arrived = threading.Event()
    with th.server("--ros2", "--ros2-prefix", "robot1", prefix="wmr/ros") as (_, port), th.client(port) as s:
        def on_sample(sample: object) -> None:
            got.append(sample.payload.to_bytes())  # type: ignore[attr-defined]
            arrived.set()

        sub = s.declare_subscriber("robot1/odom", on_sample)
        try:
            assert arrived.wait(3.0)
        finally:
            sub.undeclare()
    data = got[0]
    assert data[:4] == b"\x00\x01\x00\x00" and len(data) == 724
    # frame ids at their hand-computed offsets (after the 4-byte header: 8 stamp + 4 length).
    assert data[4 + 12 : 4 + 17] == b"odom\0"
    assert data[4 + 24 : 4 + 34] == b"base_link\0"
    # orientation w = cos(0/2) = 1 for the fake's heading 0: the 7th double of the pose at 40.
    (w,) = struct.unpack_from("<d", data, 4 + 40 + 6 * 8)
    assert w == 1.0
