"""The JSON payloads of the Zenoh key space (all `application/json`) and command validation.

The key space under a prefix P (default ``wmr/<robot.id>``) is `KEY_SPACE` at the end of this
module: each key's kind (put, liveliness token, queryable, subscriber), payload and rate. The
docs' Zenoh reference (reference/generated/zenoh.md) is generated from it and from the payload
structs' field descriptions.

With localization on, `P/pose` is the pose the controller uses and says which (`source`:
``fused`` or ``odometry``), and `P/status` carries `localization` (mode, geometry configured /
estimated / applied with sigmas, NIS, fix counts, last fix age, the estimated clock offset of an
unsynchronised source).

Replies are ``{"ok": true, ...}``; a rejected command gets an error reply (``Query.reply_err``)
``{"ok": false, "error": "<reason>"}`` and changes nothing. `t` is UNIX time in seconds (the
control cycle's wall clock); `seq` is the control cycle number, strictly increasing per key.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, TypeVar, cast

import msgspec

from wmr_drive.runtime.api import CycleSample, StatusSnapshot
from wmr_drive.runtime.trajectory_specs import KINDS as TRAJECTORY_KINDS

MAX_COMMAND_BYTES = 1 << 20  # 1 MiB: larger payloads are rejected before parsing
MAX_NESTING = 32  # a trajectory mapping is shallow; deeper JSON is rejected as malformed

T = TypeVar("T")


def doc(description: str) -> msgspec.Meta:
    """A payload field's description, beside it: `Annotated[T, doc("...")]` (the docs' Zenoh reference)."""
    return msgspec.Meta(description=description)


# An upper bound also rejects inf; every comparison rejects NaN (msgspec.json never yields NaN).
FiniteCoordinate = Annotated[float, msgspec.Meta(ge=-1.0e6, le=1.0e6)]
FiniteAngle = Annotated[float, msgspec.Meta(ge=-1.0e3, le=1.0e3)]
FiniteSpeed = Annotated[float, msgspec.Meta(ge=-1.0e3, le=1.0e3)]


class _Payload(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """Base of every payload: unknown fields are errors, values immutable."""


# --- telemetry (published) ---------------------------------------------------------------


class Pose(_Payload, frozen=True, omit_defaults=True):
    t: Annotated[float, doc("UNIX time of the control cycle")]
    seq: Annotated[int, doc("control cycle number")]
    x_m: Annotated[float, doc("x of the pose in the odometry (or fused) frame")]
    y_m: Annotated[float, doc("y of the pose")]
    theta_rad: Annotated[float, doc("heading, counter-clockwise from x")]
    v_m_s: Annotated[float, doc("body linear speed")]
    omega_rad_s: Annotated[float, doc("body angular speed")]
    source: Annotated[str | None, doc("localization on: 'fused' or 'odometry' (absent when off)")] = None


class OdomRaw(_Payload, frozen=True):
    """The raw dead reckoning (spec eq. 14, configured geometry), published beside the fused pose."""

    t: Annotated[float, doc("UNIX time of the control cycle")]
    seq: Annotated[int, doc("control cycle number")]
    x_m: Annotated[float, doc("x of the raw dead-reckoned pose")]
    y_m: Annotated[float, doc("y of the raw dead-reckoned pose")]
    theta_rad: Annotated[float, doc("heading of the raw dead-reckoned pose")]


class Errors(_Payload, frozen=True):
    """Tracking errors (docs/controllers.md §5) and the reference pose they are measured against."""

    t: Annotated[float, doc("UNIX time of the control cycle")]
    seq: Annotated[int, doc("control cycle number")]
    along_track_m: Annotated[float, doc("error along the reference's path (positive: ahead)")]
    cross_track_m: Annotated[float, doc("error across the path (positive: left of it)")]
    distance_m: Annotated[float, doc("distance from the reference point")]
    heading_rad: Annotated[float, doc("heading error, wrapped to (-pi, pi]")]
    x_ref_m: Annotated[float, doc("the reference at this instant (equal to the pose when nothing is tracked)")] = 0.0
    y_ref_m: Annotated[float, doc("y of the reference")] = 0.0
    theta_ref_rad: Annotated[float, doc("heading of the reference")] = 0.0
    v_ref_m_s: Annotated[float, doc("the reference's speed along its path (0 when nothing is tracked)")] = 0.0
    omega_ref_rad_s: Annotated[float, doc("the reference's yaw rate")] = 0.0


class Wheel(_Payload, frozen=True):
    cmd_rad_s: Annotated[float, doc("speed commanded this cycle")]
    rad_s: Annotated[float, doc("measured speed")]
    angle_rad: Annotated[float, doc("measured wheel angle (accumulated)")]


class Wheels(_Payload, frozen=True):
    t: Annotated[float, doc("UNIX time of the control cycle")]
    seq: Annotated[int, doc("control cycle number")]
    right: Annotated[Wheel, doc("the right wheel")]
    left: Annotated[Wheel, doc("the left wheel")]


class Status(_Payload, frozen=True, omit_defaults=True):
    t: Annotated[float, doc("UNIX time of publication")]
    seq: Annotated[int, doc("status message number (own counter, strictly increasing)")]
    state: Annotated[str, doc("the daemon's state: STARTING, IDLE, TRACKING, TELEOP, FAULT, ESTOP or STOPPING")]
    fault: Annotated[str | None, doc("the fault's reason while in FAULT, else null")]
    controller: Annotated[str, doc("the controller in use")]
    trajectory: Annotated[dict[str, Any] | None, doc("the trajectory being tracked (its spec) or null")]
    loop: Annotated[dict[str, float], doc("rate_hz, lateness_p99_us, cycle_p99_us, overruns")]
    drives: Annotated[dict[str, dict[str, Any]], doc("per wheel: the drive's own state, errors and counters")]
    counters: Annotated[dict[str, int], doc("the daemon's plus rejected_commands, telemetry_dropped, commands_handled")]
    link: Annotated[str, doc(
        "the worst link state: 'connected', 'reconnecting' or 'lost' (always present)")]
    links: Annotated[list[dict[str, Any]], doc("every link: name, state, error, losses, ... (always present)")]
    localization: Annotated[dict[str, Any] | None, doc(
        "localization on: mode, geometry (configured, estimated, applied), NIS, fix counts")] = None


def pose_of(s: CycleSample) -> Pose:
    return Pose(
        t=s.wall_time_s, seq=s.seq, x_m=s.x_m, y_m=s.y_m, theta_rad=s.theta_rad,
        v_m_s=s.v_m_s, omega_rad_s=s.omega_rad_s, source=s.pose_source,
    )


def odom_raw_of(s: CycleSample) -> OdomRaw:
    return OdomRaw(t=s.wall_time_s, seq=s.seq, x_m=s.odom_x_m, y_m=s.odom_y_m, theta_rad=s.odom_theta_rad)


def errors_of(s: CycleSample) -> Errors:
    return Errors(
        t=s.wall_time_s, seq=s.seq, along_track_m=s.along_track_m, cross_track_m=s.cross_track_m,
        distance_m=s.distance_m, heading_rad=s.heading_rad,
        x_ref_m=s.x_ref_m, y_ref_m=s.y_ref_m, theta_ref_rad=s.theta_ref_rad,
        v_ref_m_s=s.v_ref_m_s, omega_ref_rad_s=s.omega_ref_rad_s,
    )


def wheels_of(s: CycleSample) -> Wheels:
    return Wheels(
        t=s.wall_time_s, seq=s.seq,
        right=Wheel(cmd_rad_s=s.right_cmd_rad_s, rad_s=s.right_rad_s, angle_rad=s.right_angle_rad),
        left=Wheel(cmd_rad_s=s.left_cmd_rad_s, rad_s=s.left_rad_s, angle_rad=s.left_angle_rad),
    )


def status_of(snap: StatusSnapshot, t: float, seq: int, extra_counters: dict[str, int]) -> Status:
    """The status payload: the daemon's snapshot plus the telemetry layer's own counters."""
    counters = {**snap.counters, **extra_counters}
    return Status(
        t=t, seq=seq, state=snap.state, fault=snap.fault, controller=snap.controller,
        trajectory=snap.trajectory, loop=dict(snap.loop), drives=snap.drives, counters=counters,
        localization=snap.localization,
        link=snap.link, links=snap.links,
    )


# --- commands (received) -----------------------------------------------------------------


class Empty(_Payload, frozen=True):
    """stop, estop, reset and config take no arguments."""


class PoseCommand(_Payload, frozen=True):
    x_m: Annotated[FiniteCoordinate, doc("x of the pose to set")]
    y_m: Annotated[FiniteCoordinate, doc("y of the pose to set")]
    theta_rad: Annotated[FiniteAngle, doc("heading of the pose to set")]


class CmdVel(_Payload, frozen=True):
    v_m_s: Annotated[FiniteSpeed, doc("body linear speed setpoint (limits are applied by the daemon)")]
    omega_rad_s: Annotated[FiniteSpeed, doc("body angular speed setpoint")]


class FixMessage(_Payload, frozen=True):
    """An external pose fix on `P/fix`: the measured pose of the fix point (localization.lever_arm_m)."""

    x_m: Annotated[FiniteCoordinate, doc("measured x of the fix point")]
    y_m: Annotated[FiniteCoordinate, doc("measured y of the fix point")]
    theta_rad: Annotated[FiniteAngle | None, doc(
        "used only with std_theta_rad or localization.fix_std_theta_rad")] = None
    t_capture_s: Annotated[Annotated[float, msgspec.Meta(gt=0.0, le=1.0e11)] | None, doc(
        "UNIX time of the capture; absent: arrival minus localization.latency_s. Must not be in the future "
        "unless localization.source_clock is unsynchronised (then any clock: its offset is estimated)")] = None
    std_xy_m: Annotated[Annotated[float, msgspec.Meta(gt=0.0, le=100.0)] | None, doc(
        "the source's standard deviation per axis; absent: localization.fix_std_xy_m")] = None
    std_theta_rad: Annotated[Annotated[float, msgspec.Meta(gt=0.0, le=10.0)] | None, doc(
        "the source's heading standard deviation; absent: no heading unless configured")] = None
    source: Annotated[str, msgspec.Meta(max_length=64), doc(
        "name of the fix source (free text, for logs and counters)")] = ""


class Reply(msgspec.Struct, frozen=True, kw_only=True):
    """What every queryable answers; `error` is set exactly when ok is false."""

    ok: bool
    error: str | None = None


class RejectedCommand(Exception):
    """A payload failed validation in the telemetry layer; the message is the reason."""


_decoders: dict[type, msgspec.json.Decoder[Any]] = {}


def _raw(payload: bytes | None) -> bytes:
    data = payload or b""
    if len(data) > MAX_COMMAND_BYTES:
        raise RejectedCommand(f"payload is {len(data)} bytes, more than the limit of {MAX_COMMAND_BYTES}")
    return data


def decode_command(payload: bytes | None, kind: type[T], allow_empty: bool = False) -> T:
    """Decode and check a command payload; raises RejectedCommand with the reason.

    Empty payloads are accepted as ``{}`` only where the command takes no arguments.
    """
    data = _raw(payload)
    if not data.strip():
        if allow_empty:
            data = b"{}"
        else:
            raise RejectedCommand("payload is empty: expected a JSON object")
    decoder = _decoders.get(kind)
    if decoder is None:
        decoder = _decoders[kind] = msgspec.json.Decoder(kind)
    try:
        return cast(T, decoder.decode(data))
    except msgspec.DecodeError as exc:  # ValidationError is a subclass: wrong type, unknown field, range
        raise RejectedCommand(_reason(exc)) from None
    except RecursionError:  # absurdly deep nesting, still under the size limit
        raise RejectedCommand("invalid command: JSON nested too deeply") from None


def _reason(exc: msgspec.DecodeError) -> str:
    text = str(exc)
    if isinstance(exc, msgspec.ValidationError):
        return f"invalid command: {text}"
    return f"not valid JSON: {text}"


def decode_trajectory(payload: bytes | None) -> dict[str, Any]:
    """A trajectory mapping: a JSON object with a known `kind` and only finite numbers.

    Field names, counts and speed limits are checked by the daemon (trajectory_specs.parse_trajectory),
    which answers with CommandError.
    """
    data = _raw(payload)
    if not data.strip():
        raise RejectedCommand("payload is empty: expected a trajectory object")
    try:
        spec = msgspec.json.decode(data)
    except msgspec.DecodeError as exc:  # msgspec rejects NaN, Infinity and out-of-range numbers
        raise RejectedCommand(_reason(exc)) from None
    except RecursionError:  # absurdly deep nesting, still under the size limit
        raise RejectedCommand("invalid command: JSON nested too deeply") from None
    if not isinstance(spec, dict):
        raise RejectedCommand(f"invalid command: expected a JSON object, got {type(spec).__name__}")
    kind = spec.get("kind")
    if not isinstance(kind, str) or kind not in TRAJECTORY_KINDS:
        raise RejectedCommand(f"invalid command: `kind` must be one of {', '.join(TRAJECTORY_KINDS)}")
    _check_finite(spec, "$", 0)
    return spec


def _check_finite(value: Any, path: str, depth: int) -> None:
    if depth > MAX_NESTING:
        raise RejectedCommand(f"invalid command: nesting deeper than {MAX_NESTING} at {path}")
    if isinstance(value, float) and not math.isfinite(value):
        raise RejectedCommand(f"invalid command: non-finite number at {path}")
    if isinstance(value, dict):
        for k, v in value.items():
            _check_finite(v, f"{path}.{k}", depth + 1)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _check_finite(v, f"{path}[{i}]", depth + 1)


def ok_reply(result: dict[str, Any] | None = None) -> bytes:
    """``{"ok": true, ...}`` with the daemon's reply fields (its own `ok` cannot override)."""
    out: dict[str, Any] = {"ok": True}
    out.update((k, v) for k, v in (result or {}).items() if k != "ok")
    return msgspec.json.encode(out)


def error_reply(reason: str) -> bytes:
    return msgspec.json.encode(Reply(ok=False, error=reason))


# --- the key space -----------------------------------------------------------------------


class KeySpec(msgspec.Struct, frozen=True, kw_only=True):
    """One key under the prefix P: `suffix` as in ``P/<suffix>``; `payload` a struct of this module or a text."""

    suffix: str
    kind: str  # put, token, queryable, subscriber
    payload: type[msgspec.Struct] | str
    rate: str
    description: str


KEY_SPACE: tuple[KeySpec, ...] = (
    KeySpec(suffix="pose", kind="put", payload=Pose, rate="telemetry.rate_hz",
            description="the pose the controller uses (with localization: fused or odometry, see `source`)"),
    KeySpec(suffix="errors", kind="put", payload=Errors, rate="telemetry.rate_hz",
            description="tracking errors and the reference pose"),
    KeySpec(suffix="wheels", kind="put", payload=Wheels, rate="telemetry.rate_hz",
            description="commanded and measured wheel speeds and angles"),
    KeySpec(suffix="status", kind="put", payload=Status, rate="telemetry.status_rate_hz and on every state change",
            description="state, fault, loop figures, drives, counters and links"),
    KeySpec(suffix="odom_raw", kind="put", payload=OdomRaw, rate="telemetry.rate_hz (localization only)",
            description="the raw dead reckoning beside the fused pose"),
    KeySpec(suffix="alive", kind="token", payload="liveliness token", rate="while the daemon runs",
            description="presence: `wmr-drive monitor` lists the robots holding it"),
    KeySpec(suffix="cmd/trajectory", kind="queryable", payload="a trajectory mapping (`kind` and its fields)",
            rate="on request", description="start tracking a trajectory (checked by runtime.trajectory_specs)"),
    KeySpec(suffix="cmd/stop", kind="queryable", payload=Empty, rate="on request",
            description="decelerate to rest, then IDLE"),
    KeySpec(suffix="cmd/estop", kind="queryable", payload=Empty, rate="on request",
            description="zero and IDLE at once: ESTOP until reset"),
    KeySpec(suffix="cmd/reset", kind="queryable", payload=Empty, rate="on request",
            description="leave FAULT or ESTOP: re-arm the drives"),
    KeySpec(suffix="cmd/pose", kind="queryable", payload=PoseCommand, rate="on request",
            description="set the odometry's pose"),
    KeySpec(suffix="cmd/config", kind="queryable", payload=Empty, rate="on request",
            description="the reply carries the running config"),
    KeySpec(suffix="cmd/calibration", kind="queryable", payload=Empty, rate="on request",
            description="configured and estimated geometry (localization only)"),
    KeySpec(suffix="cmd_vel", kind="subscriber", payload=CmdVel, rate="as sent (TELEOP; no reply)",
            description="body speed setpoints; silence for safety.cmd_vel_timeout_s stops"),
    KeySpec(suffix="fix", kind="subscriber", payload=FixMessage, rate="as sent (no reply; localization only)",
            description="an external pose fix"),
)
