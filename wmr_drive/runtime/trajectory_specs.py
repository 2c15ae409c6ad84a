"""Trajectory requests on the wire: validated specs (from plain mappings) built into core trajectories.

The adapter between commands (CLI `--trajectory`, Zenoh `cmd/trajectory`) and the pure
geometry of wmr_drive.core.trajectories. Mappings (JSON-like; numbers may be int or float):

  {"kind": "line", "start": [0, 0], "end": [10, 10], "speed": 0.1}   start optional: robot position
  {"kind": "circle", "radius": 2.0, "speed": 0.1, "direction": "ccw", "turns": 1}
      or "centre": [x, y] instead of "radius" (the circle through the robot's position)
  {"kind": "waypoints", "points": [[0, 0], [2, 0], [2, 2]], "speed": 0.2}
  {"kind": "hold", "pose": [x, y, theta]}                              pose optional: where it is
  {"kind": "figure8", "radius": 1.0, "speed": 0.2, "loops": 1, "first": "ccw"}   loops, first optional
      two tangent circles of opposite direction through the start pose (wmr_drive.core.figure8)
Every kind takes an optional "accel" [m/s^2] (default `limits.linear_accel_m_s2`, never above
it): the speed profile's acceleration along the path. A circle given by radius starts tangent to
the start pose, centre on the left for "ccw" and on the right for "cw". line / waypoints / hold /
circle centre are absolute world coordinates. A hold without a pose given on the move first
decelerates along the current arc and holds where the robot comes to rest.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import replace
from typing import Any, Literal

import msgspec

from wmr_drive.core.angles import unwrap_near
from wmr_drive.core.figure8 import figure8
from wmr_drive.core.trajectories import (
    MotionLimits,
    Trajectory,
    TrajectoryError,
    circle,
    circle_start,
    decelerate,
    hold_at,
    line,
)
from wmr_drive.core.waypoints import WaypointTrajectory, waypoints

__all__ = [
    "KINDS",
    "CircleSpec",
    "Figure8Spec",
    "HoldSpec",
    "LineSpec",
    "PrebuiltWaypoints",
    "TrajectoryError",
    "TrajectorySpec",
    "WaypointsSpec",
    "parse_trajectory",
]

Pose = tuple[float, float, float]
KINDS = ("line", "circle", "waypoints", "hold", "figure8")
COORDINATE_LIMIT = 1.0e6  # |x|, |y| [m] and |theta| [rad] beyond this are rejected (as pose commands)
MAX_TURNS = 1.0e4


def _fmt(value: float) -> str:
    if math.isfinite(value) and float(value).is_integer():
        return str(int(value))
    return repr(float(value))


def _check_positive(field: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise TrajectoryError(f"{field}: expected a finite number > 0, got {_fmt(value)}")


def _check_finite(field: str, values: tuple[float, ...]) -> None:
    for i, v in enumerate(values):
        if not (math.isfinite(v) and abs(v) <= COORDINATE_LIMIT):
            raise TrajectoryError(
                f"{field}[{i}]: expected a finite number within ±{COORDINATE_LIMIT:g}, got {_fmt(v)}"
            )


def _check_at_most(field: str, value: float, limit: float | None, what: str, unit: str) -> None:
    _check_positive(field, value)
    if limit is not None and value > limit:
        raise TrajectoryError(f"{field}: expected at most the {what} {_fmt(limit)} {unit}, got {_fmt(value)}")


class TrajectorySpec(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True, tag_field="kind"):
    """A validated trajectory request. `build(...)` turns it into a samplable Trajectory."""

    accel: float | None = None  # [m/s^2] along the path; None: the limits' linear_accel_m_s2

    def validate(self, max_speed_m_s: float | None, max_accel_m_s2: float | None) -> None:
        """Checks msgspec's types cannot express (finiteness, signs, limits); raises TrajectoryError."""
        if self.accel is not None:
            _check_at_most("accel", self.accel, max_accel_m_s2, "acceleration limit", "m/s²")

    def motion_limits(self, limits: MotionLimits) -> MotionLimits:
        """`limits` with this request's accel; the angular acceleration scales with it."""
        if self.accel is None or self.accel == limits.accel_m_s2:
            return limits
        scale = self.accel / limits.accel_m_s2
        return replace(limits, accel_m_s2=self.accel, angular_accel_rad_s2=limits.angular_accel_rad_s2 * scale)

    def build(self, start_pose: Pose, limits: MotionLimits = MotionLimits(),  # noqa: B008 (frozen default)
              start_v_m_s: float = 0.0, start_omega_rad_s: float = 0.0) -> Trajectory:
        """The trajectory started at `start_pose` (x_m, y_m, theta_rad) moving at (v, omega)
        [m/s, rad/s]; may raise TrajectoryError."""
        raise NotImplementedError


class LineSpec(TrajectorySpec, tag="line", frozen=True, forbid_unknown_fields=True, kw_only=True):
    end: tuple[float, float]
    speed: float
    start: tuple[float, float] | None = None

    def validate(self, max_speed_m_s: float | None, max_accel_m_s2: float | None) -> None:
        super().validate(max_speed_m_s, max_accel_m_s2)
        _check_at_most("speed", self.speed, max_speed_m_s, "speed limit", "m/s")
        _check_finite("end", self.end)
        if self.start is not None:
            _check_finite("start", self.start)
            if self.start == self.end:
                raise TrajectoryError("end: must differ from start (zero-length line)")

    def build(self, start_pose: Pose, limits: MotionLimits = MotionLimits(),  # noqa: B008
              start_v_m_s: float = 0.0, start_omega_rad_s: float = 0.0) -> Trajectory:
        start = self.start if self.start is not None else (start_pose[0], start_pose[1])
        return line(start, self.end, self.speed, theta0_rad=start_pose[2], start_speed_m_s=start_v_m_s,
                    limits=self.motion_limits(limits))


class CircleSpec(TrajectorySpec, tag="circle", frozen=True, forbid_unknown_fields=True, kw_only=True):
    speed: float
    radius: float | None = None
    centre: tuple[float, float] | None = None
    direction: Literal["ccw", "cw"] = "ccw"
    turns: float = 1.0

    def validate(self, max_speed_m_s: float | None, max_accel_m_s2: float | None) -> None:
        super().validate(max_speed_m_s, max_accel_m_s2)
        _check_at_most("speed", self.speed, max_speed_m_s, "speed limit", "m/s")
        if (self.radius is None) == (self.centre is None):
            raise TrajectoryError("radius: give exactly one of radius or centre")
        if self.radius is not None:
            _check_positive("radius", self.radius)
            if self.radius > COORDINATE_LIMIT:
                raise TrajectoryError(f"radius: expected at most {COORDINATE_LIMIT:g} m, got {_fmt(self.radius)}")
        if self.centre is not None:
            _check_finite("centre", self.centre)
        _check_positive("turns", self.turns)
        if self.turns > MAX_TURNS:
            raise TrajectoryError(f"turns: expected at most {MAX_TURNS:g}, got {_fmt(self.turns)}")

    def build(self, start_pose: Pose, limits: MotionLimits = MotionLimits(),  # noqa: B008
              start_v_m_s: float = 0.0, start_omega_rad_s: float = 0.0) -> Trajectory:
        cx, cy, radius, theta_start = circle_start(start_pose, self.direction, radius_m=self.radius,
                                                   centre=self.centre)
        _check_yaw_rate(self.speed, radius, limits.angular_speed_rad_s, "centre" if self.centre else "radius")
        return circle((cx, cy), radius, self.speed, direction=self.direction, turns=self.turns,
                      theta_start_rad=theta_start, start_speed_m_s=start_v_m_s, limits=self.motion_limits(limits))


class WaypointsSpec(TrajectorySpec, tag="waypoints", frozen=True, forbid_unknown_fields=True, kw_only=True):
    points: list[tuple[float, float]]
    speed: float

    def validate(self, max_speed_m_s: float | None, max_accel_m_s2: float | None) -> None:
        super().validate(max_speed_m_s, max_accel_m_s2)
        _check_at_most("speed", self.speed, max_speed_m_s, "speed limit", "m/s")
        if len(self.points) < 2:
            raise TrajectoryError(f"points: expected at least 2 points, got {len(self.points)}")
        for i, p in enumerate(self.points):
            _check_finite(f"points[{i}]", p)
            if i > 0 and p == self.points[i - 1]:
                raise TrajectoryError(f"points[{i}]: equals points[{i - 1}] (zero-length segment)")

    def build(self, start_pose: Pose, limits: MotionLimits = MotionLimits(),  # noqa: B008
              start_v_m_s: float = 0.0, start_omega_rad_s: float = 0.0) -> Trajectory:
        return waypoints(self.points, self.speed, theta0_rad=start_pose[2], start_speed_m_s=start_v_m_s,
                         limits=self.motion_limits(limits))


class HoldSpec(TrajectorySpec, tag="hold", frozen=True, forbid_unknown_fields=True, kw_only=True):
    pose: tuple[float, float, float] | None = None

    def validate(self, max_speed_m_s: float | None, max_accel_m_s2: float | None) -> None:
        super().validate(max_speed_m_s, max_accel_m_s2)
        if self.pose is not None:
            _check_finite("pose", self.pose)

    def build(self, start_pose: Pose, limits: MotionLimits = MotionLimits(),  # noqa: B008
              start_v_m_s: float = 0.0, start_omega_rad_s: float = 0.0) -> Trajectory:
        if self.pose is not None:
            x, y, th = self.pose
            return hold_at((x, y, unwrap_near(th, start_pose[2])))
        if start_v_m_s == 0.0 and start_omega_rad_s == 0.0:
            return hold_at(start_pose)
        return decelerate(start_pose, start_v_m_s, start_omega_rad_s, self.motion_limits(limits))


class Figure8Spec(TrajectorySpec, tag="figure8", frozen=True, forbid_unknown_fields=True, kw_only=True):
    radius: float
    speed: float
    loops: float = 1.0
    first: Literal["ccw", "cw"] = "ccw"

    def validate(self, max_speed_m_s: float | None, max_accel_m_s2: float | None) -> None:
        super().validate(max_speed_m_s, max_accel_m_s2)
        _check_at_most("speed", self.speed, max_speed_m_s, "speed limit", "m/s")
        _check_positive("radius", self.radius)
        if self.radius > COORDINATE_LIMIT:
            raise TrajectoryError(f"radius: expected at most {COORDINATE_LIMIT:g} m, got {_fmt(self.radius)}")
        _check_positive("loops", self.loops)
        if self.loops > MAX_TURNS:
            raise TrajectoryError(f"loops: expected at most {MAX_TURNS:g}, got {_fmt(self.loops)}")

    def build(self, start_pose: Pose, limits: MotionLimits = MotionLimits(),  # noqa: B008
              start_v_m_s: float = 0.0, start_omega_rad_s: float = 0.0) -> Trajectory:
        _check_yaw_rate(self.speed, self.radius, limits.angular_speed_rad_s, "radius")
        return figure8(start_pose, self.radius, self.speed, loops=self.loops, first=self.first,
                       start_speed_m_s=start_v_m_s, limits=self.motion_limits(limits))


class PrebuiltWaypoints:
    """A waypoint trajectory built off the control thread; `build` only applies the start speed.

    Absolute points need only the robot's heading (to pick each segment heading's branch), which
    is stable over the cycle between validation and start.
    """

    __slots__ = ("trajectory",)

    def __init__(self, spec: WaypointsSpec, heading_rad: float, limits: MotionLimits) -> None:
        built = spec.build((0.0, 0.0, heading_rad), limits)
        assert isinstance(built, WaypointTrajectory)
        self.trajectory = built

    def build(self, start_pose: Pose, limits: MotionLimits = MotionLimits(),  # noqa: B008
              start_v_m_s: float = 0.0, start_omega_rad_s: float = 0.0) -> Trajectory:
        return self.trajectory.restarted(start_v_m_s) if start_v_m_s > 0.0 else self.trajectory


def _check_yaw_rate(speed: float, radius: float, limit: float | None, field: str) -> None:
    if limit is not None and speed / radius > limit:
        raise TrajectoryError(
            f"{field}: speed/radius = {speed / radius:.3g} rad/s exceeds the yaw-rate limit "
            f"{_fmt(limit)} rad/s (radius at least {speed / limit:.3g} m)"
        )


_SpecUnion = LineSpec | CircleSpec | WaypointsSpec | HoldSpec | Figure8Spec
_FIELD_IN_BACKTICKS = re.compile(r"field `([^`]*)`")
_AT_PATH = re.compile(r" - at `\$\.?(.*)`$")


def _translate(err: msgspec.ValidationError, kind: object) -> TrajectoryError:
    """msgspec's message -> `field: what was wrong`."""
    text = str(err)
    m = _AT_PATH.search(text)
    path = m.group(1) if m else ""
    what = text[: m.start()] if m else text
    named = _FIELD_IN_BACKTICKS.search(what)
    if what.startswith("Object contains unknown field") and named:
        field = f"{path}.{named.group(1)}" if path else named.group(1)
        return TrajectoryError(f"{field}: unknown field for kind {kind!r}")
    if what.startswith("Object missing required field") and named:
        field = f"{path}.{named.group(1)}" if path else named.group(1)
        return TrajectoryError(f"{field}: missing required field")
    if path == "kind":
        return TrajectoryError(f"kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    what = what[:1].lower() + what[1:]
    return TrajectoryError(f"{path or '(top level)'}: {what}")


def parse_trajectory(
    mapping: Mapping[str, Any],
    *,
    max_speed_m_s: float | None = None,
    max_waypoints: int = 10_000,
    max_angular_speed_rad_s: float | None = None,
    max_accel_m_s2: float | None = None,
) -> TrajectorySpec:
    """Validate a trajectory mapping (see the module docstring) into a TrajectorySpec.

    Rejects unknown kinds and fields, wrong types, NaN/inf, coordinates beyond ±1e6, non-positive
    or over-limit speeds (max_speed_m_s [m/s], None: no limit) and accelerations (max_accel_m_s2
    [m/s²]), circles whose yaw rate speed/radius exceeds max_angular_speed_rad_s [rad/s],
    zero-length lines/segments and more than max_waypoints points. Raises TrajectoryError whose
    message names the field.
    """
    if not isinstance(mapping, Mapping):
        raise TrajectoryError(f"(top level): expected a mapping, got {type(mapping).__name__}")
    points = mapping.get("points")
    if isinstance(points, list | tuple) and len(points) > max_waypoints:
        # Checked before conversion so a huge request costs nothing.
        raise TrajectoryError(f"points: expected at most {max_waypoints} points, got {len(points)}")
    try:
        spec: TrajectorySpec = msgspec.convert(dict(mapping), _SpecUnion)
    except msgspec.ValidationError as err:
        raise _translate(err, mapping.get("kind")) from None
    spec.validate(max_speed_m_s, max_accel_m_s2)
    if isinstance(spec, CircleSpec | Figure8Spec) and spec.radius is not None:
        _check_yaw_rate(spec.speed, spec.radius, max_angular_speed_rad_s, "radius")
    return spec
