"""The daemon's ROS 2 messages in CDR: Odometry, TFMessage and JointState out, Twist(Stamped) in.

Encoded with `wmr_drive.telemetry.cdr` (no ROS installation, no code generator). Conventions
(REP 103/105): the pose is in `odom_frame`, the body twist in `base_frame` (linear.x = v_m_s,
angular.z = omega_rad_s), orientation a yaw-only quaternion (0, 0, sin(θ/2), cos(θ/2)); all
stamps are the control cycle's UNIX time. Wheel joints: position = measured wheel angle [rad],
velocity = measured speed [rad/s], positive when the wheel rolls the robot forward; effort is
left empty (not measured), as sensor_msgs/JointState allows.

Covariances (6x6, row major, x y z roll pitch yaw) say what is known: the motion is planar and
non-holonomic, so z, roll, pitch (and the lateral, vertical and roll/pitch rates) are zero by
construction and get `CONSTRAINED_VARIANCE`; x, y, yaw and v, ω are dead-reckoned estimates
with the configured variances; every off-diagonal term is 0 (no correlation modelled).

cmd_vel: linear.x and angular.z drive the robot (bounded like the JSON cmd_vel, then the
daemon's limits); the other four components cannot be executed by a differential drive and are
ignored. Every component must be finite, and a TwistStamped's nanosec below 1e9.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from wmr_drive.runtime.api import CycleSample
from wmr_drive.telemetry.cdr import CdrError, CdrReader, CdrWriter

ODOM_FRAME = "odom"
BASE_FRAME = "base_link"
JOINT_NAMES = ("right_wheel_joint", "left_wheel_joint")
CONSTRAINED_VARIANCE = 1e-9  # not 0: some filters refuse a singular covariance
MAX_CMD_SPEED = 1.0e3  # the JSON cmd_vel's bound (FiniteSpeed); the daemon's limits come after

CmdVelType = Literal["twist", "twist_stamped", "auto"]

ODOMETRY = "nav_msgs/msg/Odometry"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
JOINT_STATE = "sensor_msgs/msg/JointState"
TWIST = "geometry_msgs/msg/Twist"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"


@dataclass(frozen=True)
class MessageOptions:
    """What the outgoing messages carry beyond the sample: frame ids, joint names, variances."""

    odom_frame: str = ODOM_FRAME
    base_frame: str = BASE_FRAME
    joint_names: tuple[str, str] = JOINT_NAMES  # right, left
    pose_variance: tuple[float, float, float] = (1e-3, 1e-3, 1e-2)  # x [m²], y [m²], yaw [rad²]
    twist_variance: tuple[float, float] = (1e-3, 1e-2)  # v [(m/s)²], ω [(rad/s)²]


def stamp_of(wall_time_s: float) -> tuple[int, int]:
    """(sec, nanosec) of a UNIX time in seconds, nanosec in [0, 1e9)."""
    # Split before scaling: wall_time_s * 1e9 is past 2**53 and would lose ~100 ns.
    sec = math.floor(wall_time_s)
    nanosec = round((wall_time_s - sec) * 1e9)
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return int(sec), int(nanosec)


def odom_key(ros2_prefix: str) -> str:
    """The zenoh-bridge-ros2dds key of ROS topic <namespace>/odom: `odom` without a namespace."""
    prefix = ros2_prefix.strip("/")
    return f"{prefix}/odom" if prefix else "odom"


def _diagonal(d: tuple[float, float, float, float, float, float]) -> list[float]:
    out = [0.0] * 36
    for i, value in enumerate(d):
        out[7 * i] = value
    return out


def pose_covariance(opts: MessageOptions) -> list[float]:
    vx, vy, vyaw = opts.pose_variance
    c = CONSTRAINED_VARIANCE
    return _diagonal((vx, vy, c, c, c, vyaw))


def twist_covariance(opts: MessageOptions) -> list[float]:
    vv, vw = opts.twist_variance
    c = CONSTRAINED_VARIANCE
    return _diagonal((vv, c, c, c, c, vw))


def _header(w: CdrWriter, wall_time_s: float, frame_id: str) -> None:
    sec, nanosec = stamp_of(wall_time_s)
    w.int32(sec)
    w.uint32(nanosec)
    w.string(frame_id)


def _yaw_quaternion(w: CdrWriter, theta_rad: float) -> None:
    half_rad = theta_rad / 2.0
    w.float64s((0.0, 0.0, math.sin(half_rad), math.cos(half_rad)))


def encode_odometry(sample: CycleSample, opts: MessageOptions | None = None) -> bytes:
    """nav_msgs/msg/Odometry: pose in odom_frame, twist in base_frame, with covariances."""
    o = opts or MessageOptions()
    w = CdrWriter()
    _header(w, sample.wall_time_s, o.odom_frame)
    w.string(o.base_frame)  # child_frame_id
    w.float64s((sample.x_m, sample.y_m, 0.0))
    _yaw_quaternion(w, sample.theta_rad)
    w.float64s(pose_covariance(o))
    w.float64s((sample.v_m_s, 0.0, 0.0, 0.0, 0.0, sample.omega_rad_s))
    w.float64s(twist_covariance(o))
    return w.bytes()


def encode_tf(sample: CycleSample, opts: MessageOptions | None = None) -> bytes:
    """tf2_msgs/msg/TFMessage with the one transform odom_frame -> base_frame."""
    o = opts or MessageOptions()
    w = CdrWriter()
    w.uint32(1)  # transforms[]
    _header(w, sample.wall_time_s, o.odom_frame)
    w.string(o.base_frame)
    w.float64s((sample.x_m, sample.y_m, 0.0))
    _yaw_quaternion(w, sample.theta_rad)
    return w.bytes()


def encode_joint_state(sample: CycleSample, opts: MessageOptions | None = None) -> bytes:
    """sensor_msgs/msg/JointState of the two wheels (right, left); effort empty (not measured)."""
    o = opts or MessageOptions()
    w = CdrWriter()
    _header(w, sample.wall_time_s, "")
    w.string_sequence(o.joint_names)
    w.float64_sequence((sample.right_angle_rad, sample.left_angle_rad))
    w.float64_sequence((sample.right_rad_s, sample.left_rad_s))
    w.float64_sequence(())
    return w.bytes()


# --- cmd_vel (received) ------------------------------------------------------------------


def _twist(r: CdrReader) -> tuple[float, float]:
    lx, _ly, _lz, _ax, _ay, az = r.finite_float64s(6, "twist")
    for value, name in ((lx, "linear.x"), (az, "angular.z")):
        if abs(value) > MAX_CMD_SPEED:
            raise CdrError(f"twist.{name} = {value:g}: beyond ±{MAX_CMD_SPEED:g}")
    r.finish()
    return lx, az


def decode_twist(payload: bytes) -> tuple[float, float]:
    """(v_m_s, omega_rad_s) of a geometry_msgs/msg/Twist; raises CdrError."""
    return _twist(CdrReader(payload))


def decode_twist_stamped(payload: bytes) -> tuple[float, float]:
    """(v_m_s, omega_rad_s) of a geometry_msgs/msg/TwistStamped; the header is checked, not used."""
    r = CdrReader(payload)
    r.int32()  # header.stamp.sec: the timeout runs on arrival (clocks of other hosts may differ)
    if r.uint32() >= 1_000_000_000:
        raise CdrError("header.stamp.nanosec: 1e9 or more")
    r.string("header.frame_id")
    return _twist(r)


# Twist is 6 float64 right after the header; TwistStamped is at least 4 + 16 + 48 bytes.
TWIST_BYTES = 4 + 48


def decode_cmd_vel(payload: bytes, kind: CmdVelType) -> tuple[float, float]:
    """Decode a cmd_vel of the configured type; `auto` tells the two apart by size."""
    if kind == "twist" or (kind == "auto" and len(payload) <= TWIST_BYTES + 3):
        return decode_twist(payload)
    return decode_twist_stamped(payload)
