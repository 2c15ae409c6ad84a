"""The one config schema: typed, frozen, with defaults and units, validated with msgspec.

Only the entry point (cli.py) loads a file; everything else receives these frozen structs or
plain values taken from them. Key names are the stable, documented user interface.

The package is the schema and knows nothing of the backends (import-linter contract
`config-knows-no-backends`): the building blocks are in base.py, the `localization` and `sim`
sections' parts in localization.py and sim.py, each drive type's `drives.<wheel>` schema in
drives/<type>.py; the `drives` section is the union of `drives.DRIVE_SCHEMAS`. The backends
import the config, and their registry maps each schema's `type` to its backend class.

Errors name the file, the key path and what was expected, e.g.
``robot.yaml: robot.wheel_radius_m: Expected `float` > 0.0``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal, TypeAlias, Union

import msgspec
import yaml

# The drive schemas and ConfigError are re-exported: `from wmr_drive.config import ...` keeps working.
from wmr_drive.config.base import ConfigError as ConfigError
from wmr_drive.config.base import DriveSection, doc
from wmr_drive.config.base import Section as _Section
from wmr_drive.config.base import WheelName as WheelName
from wmr_drive.config.drives import DRIVE_SCHEMAS
from wmr_drive.config.drives import Cia402DriveConfig as Cia402DriveConfig
from wmr_drive.config.drives import OdriveDriveConfig as OdriveDriveConfig
from wmr_drive.config.drives import RoboclawDriveConfig as RoboclawDriveConfig
from wmr_drive.config.localization import LocalizationConfig
from wmr_drive.config.sim import PoseFixesConfig, SlipEventConfig, WiringConfig, wiring_truth

# Bounded types: an upper bound also rejects inf; every comparison rejects NaN.
PositiveLength = Annotated[float, msgspec.Meta(gt=0.0, le=100.0)]
Multiplier = Annotated[float, msgspec.Meta(gt=0.1, le=10.0)]
Gain = Annotated[float, msgspec.Meta(ge=0.0, le=1.0e6)]
Seconds = Annotated[float, msgspec.Meta(ge=0.0, le=3600.0)]
PositiveSeconds = Annotated[float, msgspec.Meta(gt=0.0, le=3600.0)]
Fraction = Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
Coordinate = Annotated[float, msgspec.Meta(ge=-1.0e6, le=1.0e6)]
Port = Annotated[int, msgspec.Meta(ge=1, le=65535)]
Byte = Annotated[int, msgspec.Meta(ge=0, le=255)]
SimFirmware = Literal["0.5", "0.6"]
DeadTime = Annotated[float, msgspec.Meta(ge=0.0, le=10.0)]

ControllerName = Literal["conventional", "position_orientation", "proposed", "kanayama"]


class RobotConfig(_Section, frozen=True):
    id: Annotated[str, msgspec.Meta(pattern=r"^[A-Za-z0-9_-]{1,64}$"), doc(
        "the robot's name: the Zenoh key prefix wmr/<id> and the systemd instance")] = "wmr1"
    wheel_radius_m: Annotated[PositiveLength, doc("nominal R (paper Table I)")] = 0.11
    track_half_width_m: Annotated[PositiveLength, doc("l_a, half the wheel separation (paper Table I)")] = 0.32
    right_radius_multiplier: Annotated[Multiplier, doc("C1: effective right radius = C1 * R")] = 1.0
    left_radius_multiplier: Annotated[Multiplier, doc("C2: effective left radius = C2 * R")] = 1.0


class GainsConfig(_Section, frozen=True):
    """Controller gains keyed by the paper's symbols; unset ones take the controller's defaults."""

    K: Annotated[Gain | None, doc("conventional (eq. 9)")] = None
    Kp: Annotated[Gain | None, doc("position gain (eqs. 10, 15)")] = None
    Ko: Annotated[Gain | None, doc("orientation gain (eqs. 11, 15)")] = None
    K1: Annotated[Gain | None, doc("proposed: right wheel velocity-loop gain (eq. 23)")] = None
    K2: Annotated[Gain | None, doc("proposed: left wheel velocity-loop gain (eq. 23)")] = None
    K3: Annotated[Gain | None, doc("proposed: compensator proportional gain (eq. 22)")] = None
    K4: Annotated[Gain | None, doc("proposed: compensator integral gain (eq. 22)")] = None
    Kx: Annotated[Gain | None, doc("kanayama along-track gain")] = None
    Ky: Annotated[Gain | None, doc("kanayama cross-track gain")] = None
    Ktheta: Annotated[Gain | None, doc("kanayama heading gain")] = None
    Kn: Annotated[Gain | None, doc(
        "proposed: cross-track gain [1/s] (lateral error steers the heading; 0: the paper)")] = None

    def as_dict(self) -> dict[str, float]:
        """The gains that are set, by symbol."""
        return {f: v for f in self.__struct_fields__ if (v := getattr(self, f)) is not None}


class ControlConfig(_Section, frozen=True):
    rate_hz: Annotated[float, msgspec.Meta(ge=1.0, le=1000.0), doc("control loop rate")] = 100.0
    controller: Annotated[ControllerName, doc(
        "the tracking law (docs/controllers.md): conventional, position_orientation, proposed, kanayama")] = "proposed"
    gains: Annotated[GainsConfig, doc("controller gains by the paper's symbols")] = GainsConfig()
    feedforward: Annotated[bool | None, doc(
        "add the reference velocity (and, for proposed, acceleration) to the feedback law; unset: the "
        "controller's default (on for proposed, off for the paper's A and B)")] = None
    compensator: Annotated[Literal["reference", "literal"], doc("proposed controller's E_ref")] = "reference"
    realtime: Annotated[bool, doc("SCHED_FIFO for the control thread and locked memory")] = False
    realtime_priority: Annotated[int, msgspec.Meta(ge=1, le=99), doc(
        "SCHED_FIFO priority of the control thread (with realtime)")] = 50


class LimitsConfig(_Section, frozen=True):
    wheel_speed_rad_s: Annotated[float, msgspec.Meta(gt=0.0, le=1.0e4), doc("largest wheel speed commanded")] = 20.0
    wheel_accel_rad_s2: Annotated[float, msgspec.Meta(gt=0.0, le=1.0e6), doc(
        "largest change of a wheel's commanded speed per second")] = 100.0
    linear_speed_m_s: Annotated[float, msgspec.Meta(gt=0.0, le=100.0), doc(
        "largest body speed of a reference or cmd_vel")] = 1.5
    angular_speed_rad_s: Annotated[float, msgspec.Meta(gt=0.0, le=100.0), doc(
        "largest body yaw rate of a reference or cmd_vel")] = 6.0
    linear_accel_m_s2: Annotated[float, msgspec.Meta(gt=0.0, le=1000.0), doc(
        "reference acceleration along the path [m/s^2]: trajectories' speed profiles and cmd/stop")] = 0.5


class SafetyConfig(_Section, frozen=True):
    feedback_timeout_s: Annotated[PositiveSeconds, doc("feedback older than this from either wheel: fault")] = 0.05
    heartbeat_timeout_s: Annotated[PositiveSeconds, doc("no heartbeat (proof of life) for this long: fault")] = 0.3
    cmd_vel_timeout_s: Annotated[Seconds, doc("teleop stops when cmd_vel is silent this long; 0 disables")] = 0.5
    arm_timeout_s: Annotated[PositiveSeconds, doc("start-up: drives must reach closed loop within this")] = 3.0
    loop_stall_timeout_s: Annotated[PositiveSeconds, doc(
        "a gap between two control cycles longer than this faults: the supervisor was blind meanwhile")] = 0.2
    stop_timeout_s: Annotated[PositiveSeconds, doc("shutdown: zero and IDLE must be sent within this")] = 0.2


# `drives.<wheel>`: one schema per drive type (config/drives/<type>.py); msgspec decodes the tagged
# union of DRIVE_SCHEMAS. Type checkers see their common base: code that needs a drive type's keys
# narrows with isinstance (the backends do).
if TYPE_CHECKING:
    DriveConfig: TypeAlias = DriveSection
else:
    DriveConfig = Union[DRIVE_SCHEMAS]  # noqa: UP007 (a union built at run time)


class DrivesConfig(_Section, frozen=True):
    right: Annotated[DriveConfig, doc(
        "the right wheel's drive: its `type` selects the schema")] = OdriveDriveConfig(node_id=0, direction=1)
    left: Annotated[DriveConfig, doc(
        "the left wheel's drive, of the same type as the right one")] = OdriveDriveConfig(node_id=1, direction=-1)


class HubConfig(_Section, frozen=True):
    host: Annotated[str, doc("address the simulator's socketcand hub listens on")] = "127.0.0.1"
    port: Annotated[Port, doc("TCP port of the socketcand hub")] = 29536
    channel: Annotated[str, doc("the CAN channel name the hub announces")] = "can0"


class FaultsConfig(_Section, frozen=True):
    """Simulator fault injection; every field can also be switched at run time.

    On a simulated serial controller the same keys mean: drop_fraction: replies lost;
    delay_s: slow replies; corrupt_fraction: replies with a bad CRC; bus_stopped: the port
    vanishes (adapter unplugged); silence/error: the controller stops answering / reports an error.
    """

    drop_fraction: Annotated[Fraction, doc("share of frames (both directions) silently lost")] = 0.0
    delay_s: Annotated[Seconds, doc("extra latency of every frame the devices send")] = 0.0
    silence: Annotated[list[WheelName], doc(
        "these axes send no feedback and no heartbeat")] = msgspec.field(default_factory=list)
    deaf: Annotated[list[WheelName], doc(
        "these axes receive nothing (their watchdog trips)")] = msgspec.field(default_factory=list)
    error: Annotated[list[WheelName], doc(
        "these axes fall into an error state (and IDLE)")] = msgspec.field(default_factory=list)
    bus_stopped: Annotated[bool, doc("the whole bus goes quiet")] = False
    corrupt_fraction: Annotated[Fraction, doc("share of device frames sent corrupted")] = 0.0
    corrupt_mode: Annotated[Literal["length", "nan"], doc("how a corrupted frame is broken")] = "nan"
    slip_events: Annotated[list[SlipEventConfig], doc(
        "wheel slips (patches of ice): the exception to 'switchable at run time', a schedule in simulated "
        "time, fixed at start")] = msgspec.field(default_factory=list)


class SimConfig(_Section, frozen=True):
    right_wheel_radius_m: Annotated[PositiveLength, doc(
        "true right wheel radius (a worn wheel: one of the two radii differs)")] = 0.11
    left_wheel_radius_m: Annotated[PositiveLength, doc(
        "true left wheel radius (a worn wheel: one of the two radii differs)")] = 0.11
    motor_time_constant_s: Annotated[Seconds, doc("first-order motor velocity lag")] = 0.0
    right_motor_time_constant_s: Annotated[Seconds | None, doc("None: motor_time_constant_s")] = None
    left_motor_time_constant_s: Annotated[Seconds | None, doc("None: motor_time_constant_s")] = None
    motor_delay_s: Annotated[DeadTime, doc("dead time of each wheel's speed response to its command")] = 0.0
    right_motor_delay_s: Annotated[DeadTime | None, doc("None: motor_delay_s")] = None
    left_motor_delay_s: Annotated[DeadTime | None, doc("None: motor_delay_s")] = None
    encoder_counts_per_rev: Annotated[int, msgspec.Meta(ge=0, le=1 << 24), doc("per motor rev; 0 exact")] = 0
    right_slip_fraction: Annotated[Fraction, doc("share of the right wheel's travel lost to slip")] = 0.0
    left_slip_fraction: Annotated[Fraction, doc("share of the left wheel's travel lost to slip")] = 0.0
    right_speed_loss_rad_s: Annotated[float, msgspec.Meta(ge=0.0, le=1000.0), doc(
        "right wheel speed lost to friction at any command")] = 0.0
    left_speed_loss_rad_s: Annotated[float, msgspec.Meta(ge=0.0, le=1000.0), doc(
        "left wheel speed lost to friction at any command")] = 0.0
    start_pose: Annotated[tuple[Coordinate, Coordinate, Coordinate], doc("x_m, y_m, theta_rad")] = (0.0, 0.0, 0.0)
    track_half_width_m: Annotated[PositiveLength | None, doc(
        "the true half track; None: the believed robot.track_half_width_m (a wrong-track test sets it)")] = None
    slip_noise_m: Annotated[float, msgspec.Meta(ge=0.0, le=1.0), doc(
        "random slip: variance of each wheel's ground travel per metre rolled [m] (2.5e-5: 5 mm/m)")] = 0.0
    seed: Annotated[int, msgspec.Meta(ge=0, le=2**62), doc("of the slip noise and the pose fixes")] = 0
    pose_fixes: Annotated[PoseFixesConfig | None, doc("a simulated external pose reference from ground truth")] = None
    watchdog_timeout_s: Annotated[Seconds, doc("emulated ODrive watchdog; 0 disables")] = 0.5
    odrive_firmware: Annotated[SimFirmware | dict[WheelName, SimFirmware], doc(
        "emulated ODrive firmware, for both wheels or per wheel ({right: '0.5', left: '0.6'}; unnamed: '0.5')")] = "0.5"
    odrive_product: Annotated[Literal["pro", "s1", "micro"], doc("0.6: the product line Get_Version reports")] = "s1"
    odrive_fw_version: Annotated[tuple[Byte, Byte, Byte], doc(
        "0.6: the firmware version Get_Version reports")] = (0, 6, 10)
    bus_voltage_v: Annotated[float, msgspec.Meta(gt=0.0, le=200.0), doc(
        "ODrive DC bus: Get_Bus_Voltage_Current [V]")] = 24.0
    heartbeat_period_s: Annotated[PositiveSeconds, doc("period of the emulated drives' heartbeats")] = 0.1
    encoder_period_s: Annotated[PositiveSeconds, doc("period of the emulated drives' encoder feedback")] = 0.01
    hub: Annotated[HubConfig, doc("the socketcand hub of `wmr-drive sim`")] = HubConfig()
    pty_link: Annotated[str | None, doc("serial drives: the simulator links its pseudo-terminal at this path")] = None
    faults: Annotated[FaultsConfig, doc("fault injection, switchable at run time")] = FaultsConfig()
    wiring: Annotated[WiringConfig, doc(
        "the truth of what turns each wheel; absent: what `drives` says")] = WiringConfig()


def _default_zenoh() -> dict[str, Any]:
    return {
        "mode": "peer",
        "listen/endpoints": ["tcp/127.0.0.1:7447"],
        "scouting/multicast/enabled": False,
    }


RosName = Annotated[str, msgspec.Meta(pattern=r"^[A-Za-z0-9_]{1,64}$")]  # a frame id or joint name
ROS_NAMESPACE_PATTERN = r"^(/?[A-Za-z0-9_]+(/[A-Za-z0-9_]+)*/?)?$"
Variance = Annotated[float, msgspec.Meta(gt=0.0, le=1.0e6)]


class Ros2Config(_Section, frozen=True):
    """ROS 2 over Zenoh (telemetry.ros2): odom, tf, joint_states out, cmd_vel in."""

    enabled: Annotated[bool, doc(
        "publish odom, tf and joint_states and take cmd_vel as ROS 2 messages over Zenoh")] = False
    prefix: Annotated[str, msgspec.Meta(pattern=ROS_NAMESPACE_PATTERN), doc("ROS namespace, e.g. robot1")] = ""
    key_layout: Annotated[Literal["bridge", "rmw_zenoh"], doc("zenoh-bridge-ros2dds or rmw_zenoh keys")] = "bridge"
    domain_id: Annotated[int, msgspec.Meta(ge=0, le=232), doc("ROS_DOMAIN_ID (rmw_zenoh layout)")] = 0
    odom_frame: Annotated[RosName, doc("frame id of the odometry")] = "odom"
    base_frame: Annotated[RosName, doc("frame id of the robot body")] = "base_link"
    publish_tf: Annotated[bool, doc("false when another node (e.g. robot_localization) publishes odom -> base")] = True
    cmd_vel: Annotated[bool, doc("false: publish only, never driven from ROS")] = True
    cmd_vel_type: Annotated[Literal["twist", "twist_stamped", "auto"], doc(
        "geometry_msgs type of cmd_vel: Twist, TwistStamped, or auto (either)")] = "auto"
    joint_names: Annotated[tuple[RosName, RosName], doc(
        "joint_states names of the right and left wheel")] = ("right_wheel_joint", "left_wheel_joint")
    pose_variance: Annotated[tuple[Variance, Variance, Variance], doc("x m², y m², yaw rad²")] = (1e-3, 1e-3, 1e-2)
    twist_variance: Annotated[tuple[Variance, Variance], doc("v (m/s)², omega (rad/s)²")] = (1e-3, 1e-2)


class FoxgloveConfig(_Section, frozen=True):
    """The Foxglove WebSocket server (telemetry.foxglove); present: served."""

    host: Annotated[str, doc("address the Foxglove WebSocket server listens on")] = "127.0.0.1"
    port: Annotated[Port, doc("TCP port of the Foxglove WebSocket server")] = 8765


class TelemetryConfig(_Section, frozen=True):
    enabled: Annotated[bool, doc("open a Zenoh session: telemetry, presence and commands")] = True
    key_prefix: Annotated[str | None, doc("default: wmr/<robot.id>")] = None
    rate_hz: Annotated[float, msgspec.Meta(gt=0.0, le=1000.0), doc("rate of pose, errors and wheels")] = 50.0
    status_rate_hz: Annotated[float, msgspec.Meta(gt=0.0, le=100.0), doc(
        "rate of status (also sent on every state change)")] = 2.0
    publish_on_control_thread: Annotated[bool, doc(
        "the control thread makes the telemetry puts itself, after each cycle (no publisher thread): less "
        "CPU, but a later loop on a loaded machine (docs/performance.md, second round)")] = False
    zenoh: Annotated[dict[str, Any], doc(
        "inserted key by key into zenoh.Config (keys are Zenoh config paths such as 'listen/endpoints')",
    )] = msgspec.field(default_factory=_default_zenoh)
    zenoh_config_file: Annotated[str | None, doc("a JSON5 Zenoh config; replaces `zenoh` when set")] = None
    ros2: Annotated[Ros2Config, doc("ROS 2 messages over Zenoh")] = Ros2Config()
    foxglove: Annotated[FoxgloveConfig | None, doc("the Foxglove WebSocket server; present: served")] = None
    ros2_odom: Annotated[bool, doc("alias of ros2.enabled (older configs)")] = False
    ros2_prefix: Annotated[str, doc("alias of ros2.prefix (older configs)")] = ""

    def __post_init__(self) -> None:
        if not re.match(ROS_NAMESPACE_PATTERN, self.ros2_prefix):
            raise ValueError(f"ros2_prefix: {self.ros2_prefix!r} is not a ROS namespace such as robot1")
        if self.ros2_prefix and self.ros2.prefix and self.ros2_prefix.strip("/") != self.ros2.prefix.strip("/"):
            raise ValueError(f"ros2_prefix ({self.ros2_prefix!r}) and ros2.prefix ({self.ros2.prefix!r}) differ: "
                             "keep one")

    def prefix(self, robot_id: str) -> str:
        return self.key_prefix if self.key_prefix else f"wmr/{robot_id}"

    def ros2_settings(self) -> Ros2Config:
        """telemetry.ros2 with the older aliases ros2_odom and ros2_prefix folded in."""
        r = self.ros2
        return msgspec.structs.replace(r, enabled=r.enabled or self.ros2_odom, prefix=r.prefix or self.ros2_prefix)


def _default_bus() -> dict[str, Any]:
    return {"interface": "virtual", "channel": "wmr"}


class Config(_Section, frozen=True):
    robot: Annotated[RobotConfig, doc("the robot's geometry and name")] = RobotConfig()
    control: Annotated[ControlConfig, doc("the control loop and its controller")] = ControlConfig()
    limits: Annotated[LimitsConfig, doc("speed and acceleration limits of every command")] = LimitsConfig()
    safety: Annotated[SafetyConfig, doc("the deadlines that fault the daemon (docs/drives.md)")] = SafetyConfig()
    bus: Annotated[dict[str, Any], doc(
        "passed as keyword arguments to can.Bus, e.g. {interface: socketcan, channel: can0}",
    )] = msgspec.field(default_factory=_default_bus)
    drives: Annotated[DrivesConfig, doc("the two wheels' drives")] = DrivesConfig()
    sim: Annotated[SimConfig | None, doc("present: a simulated robot can run (embedded or `wmr-drive sim`)")] = None
    telemetry: Annotated[TelemetryConfig, doc("Zenoh telemetry, commands, ROS 2 and Foxglove")] = TelemetryConfig()
    localization: Annotated[LocalizationConfig, doc(
        "external pose fixes, online calibration (off)")] = LocalizationConfig()


_PATH_RE = re.compile(r" - at `\$(.*)`$")
_KEY_PREFIX_RE = re.compile(r"^([a-z_][a-z0-9_]*): ")  # a section's own rule names its key first


_MISSING = object()


def _lookup(raw: Any, keys: Sequence[str]) -> Any:
    node = raw
    for key in keys:
        if isinstance(node, dict) and key in node:
            node = node[key]
        elif isinstance(node, list | tuple) and key.isdigit() and int(key) < len(node):
            node = node[int(key)]
        else:
            return _MISSING
    return node


def _format_validation_error(source: str, err: msgspec.ValidationError, raw: Mapping[str, Any]) -> str:
    text = str(err)
    m = _PATH_RE.search(text)
    if m is None:
        return f"{source}: {text}"
    path = m.group(1).lstrip(".")
    path = re.sub(r"\[(\d+)\]", r".\1", path)
    what = text[: m.start()]
    key = _KEY_PREFIX_RE.match(what)
    if key is not None and path:  # a __post_init__ rule of the section at `path`: one key path
        return f"{source}: {path}.{key.group(1)}: {what[key.end():]}"
    if "got" not in what and "Invalid" not in what and path:
        value = _lookup(raw, path.split("."))
        if value is not _MISSING and not isinstance(value, dict):
            what += f", got {value!r}"
    return f"{source}: {path or '(top level)'}: {what}"


def _check_semantics(cfg: Config) -> None:
    """Cross-field rules the schema alone cannot express (the drive type's own in its check_pair)."""
    r, lft = cfg.drives.right, cfg.drives.left
    if type(r) is not type(lft):
        raise ValueError("drives: both wheels must use the same drive type")
    r.check_pair(lft, cfg.bus)
    if cfg.sim is not None:
        wiring_truth(cfg.sim.wiring, {"right": r, "left": lft})
    if cfg.localization.enabled:
        check_localization(cfg)


def check_localization(cfg: Config) -> None:
    """Rules between `localization` and `robot`, applied when localization is on (ValueError names the keys).

    The bounds clamp the estimate, so they must hold the configured geometry it starts from; a
    tool that switches localization on (`calibrate fixes`) calls this too.
    """
    lo, hi = cfg.localization.multiplier_bounds
    for side in ("right", "left"):
        value = getattr(cfg.robot, f"{side}_radius_multiplier")
        if not lo <= value <= hi:
            raise ValueError(f"localization.multiplier_bounds: expected [low, high] holding "
                             f"robot.{side}_radius_multiplier ({value}), got {[lo, hi]}")


def _set_path(raw: dict[str, Any], dotted: str, value: Any) -> None:
    keys = dotted.split(".")
    node: Any = raw
    for i, key in enumerate(keys[:-1]):
        child = node.get(key)
        if child is None:
            child = {}
            node[key] = child
        if not isinstance(child, dict):
            raise ConfigError(f"--set {dotted}: {'.'.join(keys[: i + 1])} is not a mapping")
        node = child
    node[keys[-1]] = value


def apply_overrides(raw: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """Apply `key.path=value` overrides; each value is parsed as YAML (`[0, 0, 0.785]`, `true`)."""
    for item in overrides:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r}: expected key.path=value")
        try:
            value = yaml.safe_load(text) if text.strip() else ""
        except yaml.YAMLError as exc:
            raise ConfigError(f"--set {key}: value is not valid YAML: {exc}") from exc
        _set_path(raw, key.strip(), value)
    return raw


def from_mapping(raw: Mapping[str, Any], source: str = "<config>") -> Config:
    """Validate a plain mapping (the parsed YAML) into a Config."""
    try:
        cfg = msgspec.convert(dict(raw), Config, strict=False)
    except msgspec.ValidationError as err:
        raise ConfigError(_format_validation_error(source, err, raw)) from None
    try:
        _check_semantics(cfg)
    except ValueError as err:
        raise ConfigError(f"{source}: {err}") from None
    return cfg


def load(path: str | Path, overrides: Sequence[str] = ()) -> Config:
    """Read, override and validate a YAML config file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {exc.strerror}") from None
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML: {exc}") from None
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ConfigError(f"{p}: (top level): expected a mapping of sections, got {type(raw).__name__}")
    apply_overrides(raw, overrides)
    return from_mapping(raw, str(p))


def to_builtins(cfg: Config) -> dict[str, Any]:
    """The config as plain JSON-able data (for `cmd/config` and logs)."""
    out = msgspec.to_builtins(cfg)
    assert isinstance(out, dict)
    return out


def is_finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)
