"""The JSON payloads of the Zenoh key space (all `application/json`) and command validation.

Key space under a prefix P (default ``wmr/<robot.id>``):

=================  =========  ===============================================================
key                kind       payload
=================  =========  ===============================================================
P/pose             put        `Pose` at telemetry.rate_hz
P/errors           put        `Errors` at telemetry.rate_hz
P/wheels           put        `Wheels` at telemetry.rate_hz
P/status           put        `Status` at telemetry.status_rate_hz and on every state change
P/alive            token      liveliness token while the daemon runs
P/cmd/trajectory   queryable  a trajectory mapping (checked by runtime.trajectory_specs)
P/cmd/stop         queryable  empty or ``{}``
P/cmd/estop        queryable  empty or ``{}``
P/cmd/reset        queryable  empty or ``{}``
P/cmd/pose         queryable  `PoseCommand`
P/cmd/config       queryable  empty or ``{}``; the reply carries the running config
P/cmd/calibration  queryable  empty or ``{}``; configured and estimated geometry (localization)
P/cmd_vel          subscriber `CmdVel` (no reply)
P/fix              subscriber `FixMessage`, an external pose fix (no reply; localization only)
P/odom_raw         put        `OdomRaw`, the raw dead reckoning (localization only)
=================  =========  ===============================================================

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

# An upper bound also rejects inf; every comparison rejects NaN (msgspec.json never yields NaN).
FiniteCoordinate = Annotated[float, msgspec.Meta(ge=-1.0e6, le=1.0e6, description="m")]
FiniteAngle = Annotated[float, msgspec.Meta(ge=-1.0e3, le=1.0e3, description="rad")]
FiniteSpeed = Annotated[float, msgspec.Meta(ge=-1.0e3, le=1.0e3)]


class _Payload(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """Base of every payload: unknown fields are errors, values immutable."""


# --- telemetry (published) ---------------------------------------------------------------


class Pose(_Payload, frozen=True, omit_defaults=True):
    t: float  # s, UNIX time of the control cycle
    seq: int  # control cycle number
    x_m: float
    y_m: float
    theta_rad: float
    v_m_s: float  # body linear speed
    omega_rad_s: float  # body angular speed
    source: str | None = None  # localization on: "fused" or "odometry" (absent when off)


class OdomRaw(_Payload, frozen=True):
    """The raw dead reckoning (spec eq. 14, configured geometry), published beside the fused pose."""

    t: float  # s, UNIX time
    seq: int
    x_m: float
    y_m: float
    theta_rad: float


class Errors(_Payload, frozen=True):
    """Tracking errors (docs/controllers.md §5) and the reference pose they are measured against."""

    t: float  # s, UNIX time
    seq: int
    along_track_m: float
    cross_track_m: float
    distance_m: float
    heading_rad: float
    # The reference at this instant (equal to the pose when nothing is tracked).
    x_ref_m: float = 0.0
    y_ref_m: float = 0.0
    theta_ref_rad: float = 0.0
    v_ref_m_s: float = 0.0  # the reference's speed along its path (0 when nothing is tracked)
    omega_ref_rad_s: float = 0.0  # the reference's yaw rate


class Wheel(_Payload, frozen=True):
    cmd_rad_s: float  # speed commanded this cycle
    rad_s: float  # measured speed
    angle_rad: float  # measured wheel angle (accumulated)


class Wheels(_Payload, frozen=True):
    t: float  # s, UNIX time
    seq: int
    right: Wheel
    left: Wheel


class Status(_Payload, frozen=True, omit_defaults=True):
    t: float  # s, UNIX time of publication
    seq: int  # status message number (own counter, strictly increasing)
    state: str
    fault: str | None
    controller: str
    trajectory: dict[str, Any] | None
    loop: dict[str, float]  # rate_hz, lateness_p99_us, cycle_p99_us, overruns
    drives: dict[str, dict[str, Any]]
    counters: dict[str, int]  # the daemon's plus rejected_commands, telemetry_dropped, commands_handled
    # No defaults (omit_defaults would drop them): every status says how its links are.
    link: str  # the worst link state: "connected", "reconnecting" or "lost"
    links: list[dict[str, Any]]  # each: name, state, error, losses, ...
    localization: dict[str, Any] | None = None  # localization on: see the module docstring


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
    x_m: FiniteCoordinate
    y_m: FiniteCoordinate
    theta_rad: FiniteAngle


class CmdVel(_Payload, frozen=True):
    v_m_s: FiniteSpeed  # body linear speed setpoint (limits are applied by the daemon)
    omega_rad_s: FiniteSpeed  # body angular speed setpoint


class FixMessage(_Payload, frozen=True):
    """An external pose fix on `P/fix`: the measured pose of the fix point (localization.lever_arm_m)."""

    x_m: FiniteCoordinate
    y_m: FiniteCoordinate
    theta_rad: FiniteAngle | None = None  # used only with std_theta_rad or localization.fix_std_theta_rad
    # UNIX time of the capture; absent: arrival minus localization.latency_s. Must not be in the future
    # unless localization.source_clock is unsynchronised (then any clock: its offset is estimated).
    t_capture_s: Annotated[float, msgspec.Meta(gt=0.0, le=1.0e11, description="s")] | None = None
    std_xy_m: Annotated[float, msgspec.Meta(gt=0.0, le=100.0, description="m")] | None = None
    std_theta_rad: Annotated[float, msgspec.Meta(gt=0.0, le=10.0, description="rad")] | None = None
    source: Annotated[str, msgspec.Meta(max_length=64)] = ""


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
