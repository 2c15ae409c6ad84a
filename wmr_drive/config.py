"""The one config schema: typed, frozen, with defaults and units, validated with msgspec.

Only the entry point (cli.py) loads a file; everything else receives these frozen structs or
plain values taken from them. Key names are the stable, documented user interface. Each drive
type's `drives.<wheel>` schema lives beside its backend (wmr_drive/backends/*_schema.py); the
`drives` section is the union of the registered ones.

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
from wmr_drive.backends.cia402_schema import Cia402DriveConfig as Cia402DriveConfig
from wmr_drive.backends.odrive_schema import OdriveDriveConfig as OdriveDriveConfig
from wmr_drive.backends.registry import drive_schemas
from wmr_drive.backends.roboclaw_schema import RoboclawDriveConfig as RoboclawDriveConfig
from wmr_drive.config_base import ConfigError as ConfigError
from wmr_drive.config_base import DriveSection
from wmr_drive.config_base import Section as _Section
from wmr_drive.config_base import WheelName as WheelName
from wmr_drive.config_localization import LocalizationConfig
from wmr_drive.config_sim import PoseFixesConfig, SlipEventConfig, WiringConfig, wiring_truth

# Bounded types: an upper bound also rejects inf; every comparison rejects NaN.
PositiveLength = Annotated[float, msgspec.Meta(gt=0.0, le=100.0, description="m")]
Multiplier = Annotated[float, msgspec.Meta(gt=0.1, le=10.0)]
Gain = Annotated[float, msgspec.Meta(ge=0.0, le=1.0e6)]
Seconds = Annotated[float, msgspec.Meta(ge=0.0, le=3600.0, description="s")]
PositiveSeconds = Annotated[float, msgspec.Meta(gt=0.0, le=3600.0, description="s")]
Fraction = Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
Coordinate = Annotated[float, msgspec.Meta(ge=-1.0e6, le=1.0e6)]
Port = Annotated[int, msgspec.Meta(ge=1, le=65535)]
Byte = Annotated[int, msgspec.Meta(ge=0, le=255)]
SimFirmware = Literal["0.5", "0.6"]
DeadTime = Annotated[float, msgspec.Meta(ge=0.0, le=10.0, description="s")]

ControllerName = Literal["conventional", "position_orientation", "proposed", "kanayama"]


class RobotConfig(_Section, frozen=True):
    id: Annotated[str, msgspec.Meta(pattern=r"^[A-Za-z0-9_-]{1,64}$")] = "wmr1"
    wheel_radius_m: PositiveLength = 0.11  # nominal R (paper Table I)
    track_half_width_m: PositiveLength = 0.32  # l_a, half the wheel separation (paper Table I)
    right_radius_multiplier: Multiplier = 1.0  # C1: effective right radius = C1 * R
    left_radius_multiplier: Multiplier = 1.0  # C2: effective left radius = C2 * R


class GainsConfig(_Section, frozen=True):
    """Controller gains keyed by the paper's symbols; unset ones take the controller's defaults."""

    K: Gain | None = None  # conventional (eq. 9)
    Kp: Gain | None = None  # position gain (eqs. 10, 15)
    Ko: Gain | None = None  # orientation gain (eqs. 11, 15)
    K1: Gain | None = None  # proposed: right wheel velocity-loop gain (eq. 23)
    K2: Gain | None = None  # proposed: left wheel velocity-loop gain (eq. 23)
    K3: Gain | None = None  # proposed: compensator proportional gain (eq. 22)
    K4: Gain | None = None  # proposed: compensator integral gain (eq. 22)
    Kx: Gain | None = None  # kanayama along-track gain
    Ky: Gain | None = None  # kanayama cross-track gain
    Ktheta: Gain | None = None  # kanayama heading gain
    Kn: Gain | None = None  # proposed: cross-track gain [1/s] (lateral error steers the heading; 0: the paper)

    def as_dict(self) -> dict[str, float]:
        """The gains that are set, by symbol."""
        return {f: v for f in self.__struct_fields__ if (v := getattr(self, f)) is not None}


class ControlConfig(_Section, frozen=True):
    rate_hz: Annotated[float, msgspec.Meta(ge=1.0, le=1000.0)] = 100.0
    controller: ControllerName = "proposed"
    gains: GainsConfig = GainsConfig()
    # Add the reference velocity (and, for proposed, acceleration) to the feedback law;
    # unset: the controller's default (on for proposed, off for the paper's A and B).
    feedforward: bool | None = None
    compensator: Literal["reference", "literal"] = "reference"  # proposed controller's E_ref
    realtime: bool = False  # SCHED_FIFO for the control thread and locked memory
    realtime_priority: Annotated[int, msgspec.Meta(ge=1, le=99)] = 50


class LimitsConfig(_Section, frozen=True):
    wheel_speed_rad_s: Annotated[float, msgspec.Meta(gt=0.0, le=1.0e4)] = 20.0
    wheel_accel_rad_s2: Annotated[float, msgspec.Meta(gt=0.0, le=1.0e6)] = 100.0
    linear_speed_m_s: Annotated[float, msgspec.Meta(gt=0.0, le=100.0)] = 1.5
    angular_speed_rad_s: Annotated[float, msgspec.Meta(gt=0.0, le=100.0)] = 6.0
    # Reference acceleration along the path [m/s^2]: trajectories' speed profiles and cmd/stop.
    linear_accel_m_s2: Annotated[float, msgspec.Meta(gt=0.0, le=1000.0)] = 0.5


class SafetyConfig(_Section, frozen=True):
    feedback_timeout_s: PositiveSeconds = 0.05  # feedback older than this from either wheel: fault
    heartbeat_timeout_s: PositiveSeconds = 0.3  # no heartbeat (proof of life) for this long: fault
    cmd_vel_timeout_s: Seconds = 0.5  # teleop stops when cmd_vel is silent this long; 0 disables
    arm_timeout_s: PositiveSeconds = 3.0  # start-up: drives must reach closed loop within this
    # A gap between two control cycles longer than this faults: the supervisor was blind meanwhile.
    loop_stall_timeout_s: PositiveSeconds = 0.2
    stop_timeout_s: PositiveSeconds = 0.2  # shutdown: zero and IDLE must be sent within this


# `drives.<wheel>`: one schema per drive type, each beside its backend (wmr_drive/backends/*_schema.py);
# msgspec decodes the tagged union of the registered ones. Type checkers see their common base:
# code that needs a drive type's keys narrows with isinstance (the backends do).
if TYPE_CHECKING:
    DriveConfig: TypeAlias = DriveSection
else:
    DriveConfig = Union[drive_schemas()]  # noqa: UP007 (a union built at run time)


class DrivesConfig(_Section, frozen=True):
    right: DriveConfig = OdriveDriveConfig(node_id=0, direction=1)
    left: DriveConfig = OdriveDriveConfig(node_id=1, direction=-1)


class HubConfig(_Section, frozen=True):
    host: str = "127.0.0.1"
    port: Port = 29536
    channel: str = "can0"


class FaultsConfig(_Section, frozen=True):
    """Simulator fault injection; every field can also be switched at run time.

    On a simulated serial controller the same keys mean: drop_fraction: replies lost;
    delay_s: slow replies; corrupt_fraction: replies with a bad CRC; bus_stopped: the port
    vanishes (adapter unplugged); silence/error: the controller stops answering / reports an error.
    """

    drop_fraction: Fraction = 0.0  # share of frames (both directions) silently lost
    delay_s: Seconds = 0.0  # extra latency of every frame the devices send
    silence: list[WheelName] = msgspec.field(default_factory=list)  # these axes send no feedback and no heartbeat
    deaf: list[WheelName] = msgspec.field(default_factory=list)  # these axes receive nothing (their watchdog trips)
    error: list[WheelName] = msgspec.field(default_factory=list)  # these axes fall into an error state (and IDLE)
    bus_stopped: bool = False  # the whole bus goes quiet
    corrupt_fraction: Fraction = 0.0  # share of device frames sent corrupted
    corrupt_mode: Literal["length", "nan"] = "nan"  # how a corrupted frame is broken
    # The exception to "switchable at run time": a schedule in simulated time, fixed at start.
    slip_events: list[SlipEventConfig] = msgspec.field(default_factory=list)


class SimConfig(_Section, frozen=True):
    right_wheel_radius_m: PositiveLength = 0.11  # true radii; a worn wheel is one value
    left_wheel_radius_m: PositiveLength = 0.11
    motor_time_constant_s: Seconds = 0.0  # first-order motor velocity lag
    right_motor_time_constant_s: Seconds | None = None  # None: motor_time_constant_s
    left_motor_time_constant_s: Seconds | None = None
    motor_delay_s: DeadTime = 0.0  # dead time of each wheel's speed response to its command
    right_motor_delay_s: DeadTime | None = None  # None: motor_delay_s
    left_motor_delay_s: DeadTime | None = None
    encoder_counts_per_rev: Annotated[int, msgspec.Meta(ge=0, le=1 << 24)] = 0  # per motor rev; 0 exact
    right_slip_fraction: Fraction = 0.0
    left_slip_fraction: Fraction = 0.0
    right_speed_loss_rad_s: Annotated[float, msgspec.Meta(ge=0.0, le=1000.0)] = 0.0
    left_speed_loss_rad_s: Annotated[float, msgspec.Meta(ge=0.0, le=1000.0)] = 0.0
    start_pose: tuple[Coordinate, Coordinate, Coordinate] = (0.0, 0.0, 0.0)  # x_m, y_m, theta_rad
    # The true half track; None: the believed robot.track_half_width_m (a wrong-track test sets it).
    track_half_width_m: PositiveLength | None = None
    # Random slip: variance of each wheel's ground travel per metre rolled [m] (2.5e-5: 5 mm/m).
    slip_noise_m: Annotated[float, msgspec.Meta(ge=0.0, le=1.0)] = 0.0
    seed: Annotated[int, msgspec.Meta(ge=0, le=2**62)] = 0  # of the slip noise and the pose fixes
    pose_fixes: PoseFixesConfig | None = None  # a simulated external pose reference from ground truth
    watchdog_timeout_s: Seconds = 0.5  # emulated ODrive watchdog; 0 disables
    # emulated ODrive firmware, for both wheels or per wheel ({right: "0.5", left: "0.6"}; unnamed: "0.5")
    odrive_firmware: SimFirmware | dict[WheelName, SimFirmware] = "0.5"
    odrive_product: Literal["pro", "s1", "micro"] = "s1"  # 0.6: the product line Get_Version reports
    odrive_fw_version: tuple[Byte, Byte, Byte] = (0, 6, 10)  # 0.6: the firmware version Get_Version reports
    bus_voltage_v: Annotated[float, msgspec.Meta(gt=0.0, le=200.0)] = 24.0  # ODrive DC bus: Get_Bus_Voltage_Current [V]
    heartbeat_period_s: PositiveSeconds = 0.1
    encoder_period_s: PositiveSeconds = 0.01
    hub: HubConfig = HubConfig()
    pty_link: str | None = None  # serial drives: the simulator links its pseudo-terminal at this path
    faults: FaultsConfig = FaultsConfig()
    wiring: WiringConfig = WiringConfig()  # the truth of what turns each wheel; absent: what `drives` says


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

    enabled: bool = False
    prefix: Annotated[str, msgspec.Meta(pattern=ROS_NAMESPACE_PATTERN)] = ""  # ROS namespace, e.g. robot1
    key_layout: Literal["bridge", "rmw_zenoh"] = "bridge"  # zenoh-bridge-ros2dds or rmw_zenoh keys
    domain_id: Annotated[int, msgspec.Meta(ge=0, le=232)] = 0  # ROS_DOMAIN_ID (rmw_zenoh layout)
    odom_frame: RosName = "odom"
    base_frame: RosName = "base_link"
    publish_tf: bool = True  # false when another node (e.g. robot_localization) publishes odom -> base
    cmd_vel: bool = True  # false: publish only, never driven from ROS
    cmd_vel_type: Literal["twist", "twist_stamped", "auto"] = "auto"
    joint_names: tuple[RosName, RosName] = ("right_wheel_joint", "left_wheel_joint")
    pose_variance: tuple[Variance, Variance, Variance] = (1e-3, 1e-3, 1e-2)  # x m², y m², yaw rad²
    twist_variance: tuple[Variance, Variance] = (1e-3, 1e-2)  # v (m/s)², omega (rad/s)²


class FoxgloveConfig(_Section, frozen=True):
    """The Foxglove WebSocket server (telemetry.foxglove); present: served."""

    host: str = "127.0.0.1"
    port: Port = 8765


class TelemetryConfig(_Section, frozen=True):
    enabled: bool = True
    key_prefix: str | None = None  # default: wmr/<robot.id>
    rate_hz: Annotated[float, msgspec.Meta(gt=0.0, le=1000.0)] = 50.0
    status_rate_hz: Annotated[float, msgspec.Meta(gt=0.0, le=100.0)] = 2.0
    # The control thread makes the telemetry puts itself, after each cycle (no publisher thread):
    # less CPU, but a later loop on a loaded machine (docs/performance.md, second round).
    publish_on_control_thread: bool = False
    # Inserted key by key into zenoh.Config (keys are Zenoh config paths such as "listen/endpoints").
    zenoh: dict[str, Any] = msgspec.field(default_factory=_default_zenoh)
    zenoh_config_file: str | None = None  # a JSON5 Zenoh config; replaces `zenoh` when set
    ros2: Ros2Config = Ros2Config()
    foxglove: FoxgloveConfig | None = None
    ros2_odom: bool = False  # alias of ros2.enabled (older configs)
    ros2_prefix: str = ""  # alias of ros2.prefix (older configs)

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
    robot: RobotConfig = RobotConfig()
    control: ControlConfig = ControlConfig()
    limits: LimitsConfig = LimitsConfig()
    safety: SafetyConfig = SafetyConfig()
    # Passed as keyword arguments to can.Bus, e.g. {interface: socketcan, channel: can0}.
    bus: dict[str, Any] = msgspec.field(default_factory=_default_bus)
    drives: DrivesConfig = DrivesConfig()
    sim: SimConfig | None = None  # present: a simulated robot can run (embedded or `wmr-drive sim`)
    telemetry: TelemetryConfig = TelemetryConfig()
    localization: LocalizationConfig = LocalizationConfig()  # external pose fixes, online calibration (off)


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
