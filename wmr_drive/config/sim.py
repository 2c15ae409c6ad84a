"""Config sections of the simulator's truth: slip events, the pose-fix source, the true wiring.

Part of the `sim` schema (wmr_drive.config.SimConfig): `sim.faults.slip_events`,
`sim.pose_fixes` and `sim.wiring`. Plain msgspec structs; the backends map them onto sim_bus's own parameter
types (wmr_drive/backends/sim_params.py), so the simulator never imports the config.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Annotated, Any, Literal

import msgspec

from wmr_drive.config.base import Direction, DriveSection, GearRatio, Section, WheelName, doc

SimSeconds = Annotated[float, msgspec.Meta(ge=0.0, le=1.0e6)]  # simulated time


class SlipEventConfig(Section, frozen=True):
    """One wheel loses `fraction` of its ground travel from start_s for duration_s (a patch of ice)."""

    wheel: Annotated[WheelName, doc("the wheel that slips")]
    start_s: Annotated[SimSeconds, doc("start of the slip (simulated time)")]
    duration_s: Annotated[float, msgspec.Meta(gt=0.0, le=1.0e6), doc("how long the wheel slips")]
    fraction: Annotated[float, msgspec.Meta(ge=0.0, le=1.0), doc("share of the wheel's ground travel lost meanwhile")]


_Offset = Annotated[float, msgspec.Meta(ge=-1.0e4, le=1.0e4)]  # in the fix frame


class FrameShiftConfig(Section, frozen=True):
    """From simulated time at_s on, every fix in a frame rotated by theta_rad about the origin, then moved."""

    at_s: Annotated[SimSeconds, doc("when the fix frame moves (simulated time)")]
    x_m: Annotated[_Offset, doc("the move along the fix frame's x")] = 0.0
    y_m: Annotated[_Offset, doc("the move along the fix frame's y")] = 0.0
    theta_rad: Annotated[float, msgspec.Meta(ge=-10.0, le=10.0), doc("the rotation about the fix frame's origin")] = 0.0


class PoseFixesConfig(Section, frozen=True):
    """A simulated external pose reference fed by ground truth (sim_bus/pose_fixes.py).

    In `simulate` each fix reaches the control loop through ControlCore.submit_fix at its arrival
    time; in `run` with the embedded simulator it is published as JSON on `<prefix>/fix` over Zenoh,
    the key a real source uses.
    """

    rate_hz: Annotated[float, msgspec.Meta(gt=0.0, le=1000.0), doc("fix rate")] = 5.0
    sigma_xy_m: Annotated[float, msgspec.Meta(ge=0.0, le=100.0), doc("true noise per axis")] = 0.01
    sigma_theta_rad: Annotated[Annotated[float, msgspec.Meta(ge=0.0, le=10.0)] | None, doc("None: no heading")] = None
    latency_s: Annotated[float, msgspec.Meta(ge=0.0, le=10.0), doc("capture to arrival")] = 0.1
    jitter_s: Annotated[float, msgspec.Meta(ge=0.0, le=10.0), doc("arrival +- U(jitter)")] = 0.0
    clock_offset_s: Annotated[float, msgspec.Meta(ge=-3600.0, le=3600.0), doc("source clock - true")] = 0.0
    outlier_fraction: Annotated[float, msgspec.Meta(ge=0.0, le=1.0), doc("share of fixes displaced by outlier_m")] = 0.0
    outlier_m: Annotated[float, msgspec.Meta(ge=0.0, le=1000.0), doc("outlier displacement [m]")] = 0.5
    start_s: Annotated[SimSeconds, doc("first capture (simulated time)")] = 0.0
    stop_s: Annotated[Annotated[float, msgspec.Meta(gt=0.0, le=1.0e6)] | None, doc("None: never stops")] = None
    lever_arm_m: Annotated[tuple[float, float], doc("the marker in the robot frame (x forward, y left)")] = (0.0, 0.0)
    frame_scale: Annotated[float, msgspec.Meta(gt=0.5, lt=2.0), doc("the reference frame's scale error")] = 1.0
    phase_s: Annotated[float, msgspec.Meta(ge=0.0, le=10.0), doc("capture offset to the control ticks")] = 0.0
    std_xy_m: Annotated[Annotated[float, msgspec.Meta(gt=0.0, le=100.0)] | None, doc("reported; None: the true")] = None
    std_theta_rad: Annotated[Annotated[float, msgspec.Meta(gt=0.0, le=10.0)] | None, doc(
        "reported; None: the true")] = None
    source: Annotated[str, msgspec.Meta(max_length=64), doc("the `source` field of each fix")] = "sim"
    first_offset_m: Annotated[tuple[_Offset, _Offset], doc(
        "offset (x, y) added to the first first_offset_count fixes")] = (0.0, 0.0)
    first_offset_count: Annotated[int, msgspec.Meta(ge=0, le=1_000_000), doc(
        "how many of the first fixes are moved by first_offset_m")] = 0
    frame_shift: Annotated[FrameShiftConfig | None, doc(
        "a move of the fix frame during the run; None: it never moves")] = None

    def __post_init__(self) -> None:
        # A window that ends before it starts would give no fix at all, silently.
        if self.stop_s is not None and not self.start_s < self.stop_s:
            raise ValueError(f"stop_s: expected more than start_s ({self.start_s}), got {self.stop_s}")


class WheelWiringConfig(Section, frozen=True):
    """`sim.wiring.<wheel>`: what really turns this wheel; every field absent = what `drives.<wheel>` says.

    node_id (ODrive, CiA 402) or channel (RoboClaw: M1/M2 or 1/2, with address when the pair is
    on two controllers): the drive that really turns the wheel, one of the configured pair (a
    swap names the other one); direction: the true sign (+1: positive motor turns drive the
    robot forward, as `drives.<wheel>.direction`); gear_ratio: the true motor turns per wheel
    turn (the encoder counts motor turns, so a wrong belief shows as a scale error).
    """

    node_id: Annotated[Annotated[int, msgspec.Meta(ge=0, le=127)] | None, doc(
        "the node id of the drive that really turns this wheel (ODrive, CiA 402)")] = None
    address: Annotated[Annotated[int, msgspec.Meta(ge=0x80, le=0x87)] | None, doc(
        "RoboClaw: the address of the controller that really turns this wheel")] = None
    channel: Annotated[Literal["M1", "M2", 1, 2] | None, doc(
        "RoboClaw: the channel that really turns this wheel")] = None
    direction: Annotated[Direction | None, doc(
        "the true sign: +1: positive motor turns drive the robot forward")] = None
    gear_ratio: Annotated[GearRatio | None, doc("the true motor turns per wheel turn")] = None

    @property
    def channel_name(self) -> str | None:
        """The channel as the RoboClaw schema spells it ("M1"/"M2"), or None."""
        return None if self.channel is None else self.channel if isinstance(self.channel, str) else f"M{self.channel}"

    @property
    def is_default(self) -> bool:
        return all(getattr(self, f) is None for f in self.__struct_fields__)


class WiringConfig(Section, frozen=True):
    """`sim.wiring`: the simulated robot built as it really is (swapped, reversed, wrongly geared)."""

    right: Annotated[WheelWiringConfig, doc("what really turns the right wheel")] = WheelWiringConfig()
    left: Annotated[WheelWiringConfig, doc("what really turns the left wheel")] = WheelWiringConfig()

    def wheel(self, name: WheelName) -> WheelWiringConfig:
        return self.right if name == "right" else self.left


@dataclass(frozen=True)
class WheelTruth:
    """How one simulated wheel is really built: `drive` ("right"/"left") is the configured drive
    (`drives.<drive>`) that turns it, `key` that drive's node_id or (address, channel);
    direction and gear_ratio are the true ones (motor turns per wheel turn)."""

    drive: WheelName
    key: tuple[Any, ...]
    direction: int
    gear_ratio: float


_WHEELS: tuple[WheelName, WheelName] = ("right", "left")


def _drive_key(drive: DriveSection) -> tuple[Any, ...]:
    """What names a drive on its link: (node_id,) on CAN, (address, channel) on a RoboClaw."""
    if hasattr(drive, "node_id"):
        return (drive.node_id,)
    return (getattr(drive, "address", None), getattr(drive, "channel", None))


def _key_text(key: tuple[Any, ...]) -> str:
    return f"node_id {key[0]}" if len(key) == 1 else f"address 0x{key[0]:02X} channel {key[1]}"


def _wanted_key(w: WheelWiringConfig, own: DriveSection, path: str) -> tuple[Any, ...]:
    own_key = _drive_key(own)
    if len(own_key) == 1:
        if w.address is not None or w.channel is not None:
            raise ValueError(f"{path}: a CAN drive is wired by node_id, not by address or channel")
        return (own_key[0] if w.node_id is None else w.node_id,)
    if w.node_id is not None:
        raise ValueError(f"{path}.node_id: a RoboClaw channel is wired by channel (and address), not node_id")
    channel = w.channel_name
    return (own_key[0] if w.address is None else w.address, own_key[1] if channel is None else channel)


def wheel_truth(wiring: WiringConfig, drives: Mapping[WheelName, DriveSection], wheel: WheelName) -> WheelTruth:
    """The truth of `wheel`: which configured drive turns it, with which sign and gear (ValueError naming the key)."""
    w, own = wiring.wheel(wheel), drives[wheel]
    path = f"sim.wiring.{wheel}"
    wanted = _wanted_key(w, own, path)
    direction = int(getattr(own, "direction", 1)) if w.direction is None else w.direction
    gear = float(getattr(own, "gear_ratio", 1.0)) if w.gear_ratio is None else w.gear_ratio
    if w.is_default:  # as configured, even where the two keys cannot tell the drives apart (two ports)
        return WheelTruth(wheel, wanted, direction, gear)
    for name in (wheel, "left" if wheel == "right" else "right"):  # its own drive first (two alike ports)
        if _drive_key(drives[name]) == wanted:
            return WheelTruth(name, wanted, direction, gear)
    field = "node_id" if len(wanted) == 1 else ("address" if w.address is not None else "channel")
    pair = " or ".join(f"{_key_text(_drive_key(drives[n]))} (drives.{n})" for n in _WHEELS)
    raise ValueError(f"{path}.{field}: expected the drive of {pair}, got {_key_text(wanted)}")


def wiring_truth(wiring: WiringConfig, drives: Mapping[WheelName, DriveSection]) -> dict[WheelName, WheelTruth]:
    """Both wheels' truth; the wiring must name each configured drive once (as configured, or the two swapped)."""
    truth = {wheel: wheel_truth(wiring, drives, wheel) for wheel in _WHEELS}
    if truth["right"].drive == truth["left"].drive:
        field = "node_id" if len(truth["left"].key) == 1 else "channel"
        raise ValueError(f"sim.wiring.left.{field}: both wheels are wired to drives.{truth['left'].drive} "
                         f"({_key_text(truth['left'].key)}); a swap names the other drive on both wheels")
    return truth
