"""Where ROS 2 topics live in the Zenoh key space: zenoh-bridge-ros2dds or rmw_zenoh layout.

``bridge`` (zenoh-bridge-ros2dds): ROS topic ``/<ns>/odom`` is key ``<ns>/odom`` (``odom``
without a namespace), the payload is the raw CDR, and the bridge creates the DDS readers and
writers itself. A bridge started with ``--namespace /<ns>`` strips that namespace on its side:
key ``<ns>/odom`` is ``/odom`` for the ROS nodes behind it.

``rmw_zenoh`` (ROS 2's own Zenoh middleware, Jazzy and later): a topic is key
``<domain_id>/<ns>/odom/nav_msgs::msg::dds_::Odometry_/RIHS01_<sha256>`` (DDS type name and the
REP-2016 type hash: publisher and subscriber match only for the same type definition). Every
sample carries an attachment: int64 sequence number, int64 source time [ns since the UNIX epoch],
the gid length 16 and a 16-byte gid, little endian (rmw_zenoh drops samples without it). The
graph (`ros2 topic list`, `ros2 node list`) is made of liveliness tokens under ``@ros2_lv``,
declared here for one node, its publishers and its cmd_vel subscription. Our gids are a hash
of each token; rmw_zenoh derives its own with XXH3, so `ros2 topic info -v` may show another gid
than the one our samples carry: nothing depends on it but that display.
"""

from __future__ import annotations

import hashlib
import struct
from dataclasses import dataclass, field
from typing import Literal

from wmr_drive.telemetry import ros2

KeyLayout = Literal["bridge", "rmw_zenoh"]

# DDS type name and type hash of each message (rosidl, Jazzy and later; checked by the tests
# against rosbags' own computation).
TYPES: dict[str, tuple[str, str]] = {
    ros2.ODOMETRY: ("nav_msgs::msg::dds_::Odometry_",
                    "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"),
    ros2.TF_MESSAGE: ("tf2_msgs::msg::dds_::TFMessage_",
                      "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"),
    ros2.JOINT_STATE: ("sensor_msgs::msg::dds_::JointState_",
                       "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"),
    ros2.TWIST: ("geometry_msgs::msg::dds_::Twist_",
                 "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"),
    ros2.TWIST_STAMPED: ("geometry_msgs::msg::dds_::TwistStamped_",
                         "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64"),
}
GID_BYTES = 16
# rmw_zenoh's compact QoS: reliable, volatile, keep last (its defaults: empty) with depth 10;
# deadline, lifespan and liveliness at their defaults.
QOS_DEPTH_10 = "::,10:,:,:,,"


@dataclass(frozen=True)
class Ros2Settings:
    """The ROS 2 side of the telemetry, as plain values (built from telemetry.ros2 by the CLI)."""

    prefix: str = ""  # ROS namespace, e.g. "robot1" (leading/trailing slashes ignored)
    key_layout: KeyLayout = "bridge"
    domain_id: int = 0  # ROS_DOMAIN_ID (rmw_zenoh layout only)
    publish_tf: bool = True
    cmd_vel: bool = True  # subscribe to cmd_vel; False: publish only
    cmd_vel_type: ros2.CmdVelType = "auto"
    node_name: str = "wmr_drive"  # the node rmw_zenoh's graph shows
    messages: ros2.MessageOptions = field(default_factory=ros2.MessageOptions)

    @property
    def namespace(self) -> str:
        return self.prefix.strip("/")

    def topic_name(self, topic: str) -> str:
        """The fully qualified ROS name, e.g. /robot1/odom."""
        return f"/{self.namespace}/{topic}" if self.namespace else f"/{topic}"


def topic_key(s: Ros2Settings, topic: str, type_name: str) -> str:
    """The key a publisher of `topic` (relative ROS name, e.g. "odom") puts on."""
    fqn = s.topic_name(topic).lstrip("/")
    if s.key_layout == "bridge":
        return fqn
    dds_name, type_hash = TYPES[type_name]
    return f"{s.domain_id}/{fqn}/{dds_name}/{type_hash}"


def cmd_vel_subscriptions(s: Ros2Settings) -> list[tuple[str, ros2.CmdVelType]]:
    """(key expression, how to decode what arrives on it) for each cmd_vel subscriber.

    The bridge layout has one key for both types (told apart by size under `auto`); rmw_zenoh
    keys name the type, so `auto` subscribes to both. The hash is a wildcard there: a sender
    built against another message revision still reaches the decoder, which checks the bytes.
    """
    if s.key_layout == "bridge":
        return [(s.topic_name("cmd_vel").lstrip("/"), s.cmd_vel_type)]
    kinds: list[ros2.CmdVelType] = ["twist", "twist_stamped"] if s.cmd_vel_type == "auto" else [s.cmd_vel_type]
    out: list[tuple[str, ros2.CmdVelType]] = []
    for kind in kinds:
        dds_name, _ = TYPES[ros2.TWIST if kind == "twist" else ros2.TWIST_STAMPED]
        out.append((f"{s.domain_id}/{s.topic_name('cmd_vel').lstrip('/')}/{dds_name}/*", kind))
    return out


def attachment(sequence_number: int, source_time_ns: int, gid: bytes) -> bytes:
    """rmw_zenoh's per-sample attachment (zenoh-ext serialization of int64, int64, uint8[16])."""
    if len(gid) != GID_BYTES:
        raise ValueError(f"gid must be {GID_BYTES} bytes")
    return struct.pack("<qqB", sequence_number, source_time_ns, GID_BYTES) + gid


def parse_attachment(data: bytes) -> tuple[int, int, bytes]:
    """(sequence_number, source_time_ns, gid) of an attachment; ValueError if malformed."""
    if len(data) != 17 + GID_BYTES or data[16] != GID_BYTES:
        raise ValueError(f"not an rmw_zenoh attachment: {len(data)} bytes")
    seq, stamp_ns = struct.unpack_from("<qq", data)
    return seq, stamp_ns, bytes(data[17:])


def _mangle(name: str) -> str:
    return name.replace("/", "%")


def _node_part(s: Ros2Settings, zid: str, entity_id: int, kind: str) -> str:
    ns = _mangle(f"/{s.namespace}") if s.namespace else "%"
    return f"@ros2_lv/{s.domain_id}/{zid}/0/{entity_id}/{kind}/%/{ns}/{s.node_name}"


def node_token(s: Ros2Settings, zid: str) -> str:
    """Liveliness key of our node (entity kind NN, node id 0, no SROS enclave)."""
    return _node_part(s, zid, 0, "NN")


def endpoint_token(s: Ros2Settings, zid: str, entity_id: int, publisher: bool, topic: str, type_name: str) -> str:
    """Liveliness key of a publisher (MP) or subscription (MS) of our node."""
    dds_name, type_hash = TYPES[type_name]
    kind = "MP" if publisher else "MS"
    return (f"{_node_part(s, zid, entity_id, kind)}/{_mangle(s.topic_name(topic))}/{dds_name}/{type_hash}/"
            f"{QOS_DEPTH_10}")


def gid_of(token_key: str) -> bytes:
    """A stable 16-byte id of one endpoint (its token, hashed)."""
    return hashlib.blake2b(token_key.encode(), digest_size=GID_BYTES).digest()
