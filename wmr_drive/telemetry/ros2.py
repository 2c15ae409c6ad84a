"""nav_msgs/msg/Odometry in CDR for ROS 2, published on Zenoh for zenoh-bridge-ros2dds.

The bridge maps ROS topic ``/odom`` to key ``odom`` (``<namespace>/odom`` with a namespace) and
writes the raw CDR payload into DDS. Encoding: XCDR1, little endian, 4-byte encapsulation header
``00 01 00 00``, done by pycdr2 (optional dependency, extra ``ros2``).

Frames: header.frame_id ``odom``, child_frame_id ``base_link``; the twist is in the child frame
(linear.x = v_m_s, angular.z = omega_rad_s), as ROS expects. Covariances are zero (unknown).
"""

import math
from dataclasses import dataclass, field

from wmr_drive.runtime.api import CycleSample

ODOM_FRAME = "odom"
BASE_FRAME = "base_link"

# pycdr2 resolves field annotations by name in this module's globals: the IDL classes must live
# at module level, with real (not postponed) annotations, hence no `from __future__ import`.
try:
    from pycdr2 import IdlStruct
    from pycdr2.types import array, float64, int32, uint32

    _HAVE_PYCDR2 = True
except ImportError:  # optional extra `ros2`
    _HAVE_PYCDR2 = False

if _HAVE_PYCDR2:

    @dataclass
    class Time(IdlStruct, typename="builtin_interfaces/msg/Time"):
        sec: int32
        nanosec: uint32

    @dataclass
    class Header(IdlStruct, typename="std_msgs/msg/Header"):
        stamp: Time
        frame_id: str

    @dataclass
    class Point(IdlStruct, typename="geometry_msgs/msg/Point"):
        x: float64
        y: float64
        z: float64

    @dataclass
    class Quaternion(IdlStruct, typename="geometry_msgs/msg/Quaternion"):
        x: float64
        y: float64
        z: float64
        w: float64

    @dataclass
    class Pose(IdlStruct, typename="geometry_msgs/msg/Pose"):
        position: Point
        orientation: Quaternion

    @dataclass
    class PoseWithCovariance(IdlStruct, typename="geometry_msgs/msg/PoseWithCovariance"):
        pose: Pose
        covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)

    @dataclass
    class Vector3(IdlStruct, typename="geometry_msgs/msg/Vector3"):
        x: float64
        y: float64
        z: float64

    @dataclass
    class Twist(IdlStruct, typename="geometry_msgs/msg/Twist"):
        linear: Vector3
        angular: Vector3

    @dataclass
    class TwistWithCovariance(IdlStruct, typename="geometry_msgs/msg/TwistWithCovariance"):
        twist: Twist
        covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)

    @dataclass
    class Odometry(IdlStruct, typename="nav_msgs/msg/Odometry"):
        header: Header
        child_frame_id: str
        pose: PoseWithCovariance
        twist: TwistWithCovariance


class Ros2Unavailable(Exception):
    """pycdr2 is not installed (pip install 'wmr-drive[ros2]')."""


def odom_key(ros2_prefix: str) -> str:
    """The Zenoh key of ROS topic <namespace>/odom: `odom` without a namespace."""
    prefix = ros2_prefix.strip("/")
    return f"{prefix}/odom" if prefix else "odom"




def check_available() -> None:
    """Raise Ros2Unavailable now rather than at the first publish."""
    if not _HAVE_PYCDR2:
        raise Ros2Unavailable("ros2_odom needs pycdr2: pip install 'wmr-drive[ros2]'")


def stamp_of(wall_time_s: float) -> tuple[int, int]:
    """(sec, nanosec) of a UNIX time in seconds, nanosec in [0, 1e9)."""
    # Split before scaling: wall_time_s * 1e9 is past 2**53 and would lose ~100 ns.
    sec = math.floor(wall_time_s)
    nanosec = round((wall_time_s - sec) * 1e9)
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return int(sec), int(nanosec)


def encode_odometry(sample: CycleSample) -> bytes:
    """The CDR bytes (with encapsulation header) of nav_msgs/msg/Odometry for this cycle."""
    check_available()
    sec, nanosec = stamp_of(sample.wall_time_s)
    half_rad = sample.theta_rad / 2.0
    msg = Odometry(
        header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=ODOM_FRAME),
        child_frame_id=BASE_FRAME,
        pose=PoseWithCovariance(
            pose=Pose(
                position=Point(x=sample.x_m, y=sample.y_m, z=0.0),
                # Yaw-only rotation: q = (0, 0, sin(θ/2), cos(θ/2)).
                orientation=Quaternion(x=0.0, y=0.0, z=math.sin(half_rad), w=math.cos(half_rad)),
            )
        ),
        twist=TwistWithCovariance(
            twist=Twist(
                linear=Vector3(x=sample.v_m_s, y=0.0, z=0.0),
                angular=Vector3(x=0.0, y=0.0, z=sample.omega_rad_s),
            )
        ),
    )
    data = msg.serialize()
    assert isinstance(data, bytes)
    return data
