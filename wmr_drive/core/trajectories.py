"""Reference trajectories: validated specs (from plain mappings) and their samplers.

# spec: controllers.md §4. A trajectory gives, at time t [s] since it started, the reference
# pose (x_d, y_d [m], theta_d [rad]) and velocity (v_r [m/s], omega_r [rad/s]); after its end
# it holds the final pose with v_r = omega_r = 0. theta_d is unwrapped and continuous, and
# `build()` puts it on the branch nearest the start heading, so theta_d - theta_0 (the proposed
# controller's E_ref) never carries a spurious 2 pi.

Mappings (JSON-like; numbers may be int or float):
  {"kind": "line", "start": [0, 0], "end": [10, 10], "speed": 0.1}   start optional: robot position
  {"kind": "circle", "radius": 2.0, "speed": 0.1, "direction": "ccw", "turns": 1}
      or "centre": [x, y] instead of "radius" (the circle through the robot's position)
  {"kind": "waypoints", "points": [[0, 0], [2, 0], [2, 2]], "speed": 0.2}
  {"kind": "hold", "pose": [x, y, theta]}                              pose optional: start pose
A circle given by radius starts tangent to the start pose, centre on the left for "ccw" and on
the right for "cw". line / waypoints / hold / circle centre are absolute world coordinates.

Pure: no clock; `sample(t_s)` is O(1) (O(log n) for waypoints) and allocation-free when an
output `Reference` is passed in.
"""

from __future__ import annotations

import bisect
import itertools
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import msgspec

from wmr_drive.core.angles import unwrap_near, wrap_to_pi

__all__ = [
    "CircleSpec",
    "HoldSpec",
    "LineSpec",
    "Reference",
    "Trajectory",
    "TrajectoryError",
    "TrajectorySpec",
    "WaypointsSpec",
    "from_mapping",
    "hold_at",
    "parse_trajectory",
]

Pose = tuple[float, float, float]
KINDS = ("line", "circle", "waypoints", "hold")


class TrajectoryError(ValueError):
    """An invalid trajectory; the message starts with the offending field, e.g. `speed: ...`."""


@dataclass(slots=True)
class Reference:
    """The reference at one instant: pose [m, m, rad] (theta unwrapped) and velocity [m/s, rad/s]."""

    x_m: float = 0.0
    y_m: float = 0.0
    theta_rad: float = 0.0
    v_m_s: float = 0.0
    omega_rad_s: float = 0.0


def _fmt(value: float) -> str:
    if math.isfinite(value) and float(value).is_integer():
        return str(int(value))
    return repr(float(value))


def _check_positive(field: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise TrajectoryError(f"{field}: expected a finite number > 0, got {_fmt(value)}")


COORDINATE_LIMIT = 1.0e6  # |x|, |y| [m] and |theta| [rad] beyond this are rejected (as pose commands)
MAX_TURNS = 1.0e4


def _check_finite(field: str, values: tuple[float, ...]) -> None:
    for i, v in enumerate(values):
        if not (math.isfinite(v) and abs(v) <= COORDINATE_LIMIT):
            raise TrajectoryError(
                f"{field}[{i}]: expected a finite number within ±{COORDINATE_LIMIT:g}, got {_fmt(v)}"
            )


def _check_speed(value: float, max_speed_m_s: float | None) -> None:
    _check_positive("speed", value)
    if max_speed_m_s is not None and value > max_speed_m_s:
        raise TrajectoryError(f"speed: expected at most the speed limit {_fmt(max_speed_m_s)} m/s, got {_fmt(value)}")


# --------------------------------------------------------------------------- specs (validated input)


class TrajectorySpec(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True, tag_field="kind"):
    """A validated trajectory request. `build(start_pose)` turns it into a samplable Trajectory."""

    def validate(self, max_speed_m_s: float | None) -> None:
        """Checks msgspec's types cannot express (finiteness, signs, limits); raises TrajectoryError."""
        raise NotImplementedError

    def build(self, start_pose: Pose) -> Trajectory:
        """The trajectory started at `start_pose` (x_m, y_m, theta_rad); may raise TrajectoryError."""
        raise NotImplementedError


class LineSpec(TrajectorySpec, tag="line", frozen=True, forbid_unknown_fields=True, kw_only=True):
    end: tuple[float, float]
    speed: float
    start: tuple[float, float] | None = None

    def validate(self, max_speed_m_s: float | None) -> None:
        _check_speed(self.speed, max_speed_m_s)
        _check_finite("end", self.end)
        if self.start is not None:
            _check_finite("start", self.start)
            if self.start == self.end:
                raise TrajectoryError("end: must differ from start (zero-length line)")

    def build(self, start_pose: Pose) -> Trajectory:
        start = self.start if self.start is not None else (start_pose[0], start_pose[1])
        if start == self.end:
            raise TrajectoryError("end: equals the start position (zero-length line)")
        return _Polyline("line", (start, self.end), self.speed, start_pose[2])


class CircleSpec(TrajectorySpec, tag="circle", frozen=True, forbid_unknown_fields=True, kw_only=True):
    speed: float
    radius: float | None = None
    centre: tuple[float, float] | None = None
    direction: Literal["ccw", "cw"] = "ccw"
    turns: float = 1.0

    def validate(self, max_speed_m_s: float | None) -> None:
        _check_speed(self.speed, max_speed_m_s)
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

    def build(self, start_pose: Pose) -> Trajectory:
        x0, y0, th0 = start_pose
        sign = 1.0 if self.direction == "ccw" else -1.0
        if self.radius is not None:
            radius = self.radius
            # Centre on the left of the start heading for ccw, on the right for cw.
            cx = x0 - sign * radius * math.sin(th0)
            cy = y0 + sign * radius * math.cos(th0)
            theta_start = th0
        else:
            assert self.centre is not None
            cx, cy = self.centre
            dx, dy = x0 - cx, y0 - cy
            radius = math.hypot(dx, dy)
            if not radius > 0.0:
                raise TrajectoryError("centre: equals the start position (zero radius)")
            # Position on the circle is c + sign * D * (sin th, -cos th): solve for th.
            theta_start = unwrap_near(math.atan2(sign * dx, -sign * dy), th0)
        return _Circle(cx, cy, radius, self.speed, sign, self.turns, theta_start)


class WaypointsSpec(TrajectorySpec, tag="waypoints", frozen=True, forbid_unknown_fields=True, kw_only=True):
    points: list[tuple[float, float]]
    speed: float

    def validate(self, max_speed_m_s: float | None) -> None:
        _check_speed(self.speed, max_speed_m_s)
        if len(self.points) < 2:
            raise TrajectoryError(f"points: expected at least 2 points, got {len(self.points)}")
        for i, p in enumerate(self.points):
            _check_finite(f"points[{i}]", p)
            if i > 0 and p == self.points[i - 1]:
                raise TrajectoryError(f"points[{i}]: equals points[{i - 1}] (zero-length segment)")

    def build(self, start_pose: Pose) -> Trajectory:
        return _Polyline("waypoints", tuple(self.points), self.speed, start_pose[2])


class HoldSpec(TrajectorySpec, tag="hold", frozen=True, forbid_unknown_fields=True, kw_only=True):
    pose: tuple[float, float, float] | None = None

    def validate(self, max_speed_m_s: float | None) -> None:
        if self.pose is not None:
            _check_finite("pose", self.pose)

    def build(self, start_pose: Pose) -> Trajectory:
        if self.pose is None:
            return _Hold(*start_pose)
        x, y, th = self.pose
        return _Hold(x, y, unwrap_near(th, start_pose[2]))


_SpecUnion = LineSpec | CircleSpec | WaypointsSpec | HoldSpec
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
) -> TrajectorySpec:
    """Validate a trajectory mapping (see the module docstring) into a TrajectorySpec.

    Rejects unknown kinds and fields, wrong types, NaN/inf, coordinates beyond ±1e6, non-positive
    or over-limit speeds (max_speed_m_s [m/s], None: no limit), circles whose yaw rate
    speed/radius exceeds max_angular_speed_rad_s [rad/s], zero-length lines/segments and more
    than max_waypoints points. Raises TrajectoryError whose message names the field.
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
    spec.validate(max_speed_m_s)
    if isinstance(spec, CircleSpec) and spec.radius is not None and max_angular_speed_rad_s is not None:
        omega = spec.speed / spec.radius
        if omega > max_angular_speed_rad_s:
            raise TrajectoryError(
                f"radius: speed/radius = {omega:.3g} rad/s exceeds the yaw-rate limit "
                f"{_fmt(max_angular_speed_rad_s)} rad/s (radius at least {spec.speed / max_angular_speed_rad_s:.3g} m)"
            )
    return spec


from_mapping = parse_trajectory  # the name daemon_api.py refers to


# --------------------------------------------------------------------------- samplers


class Trajectory:
    """A reference trajectory started at t = 0. Subclasses implement `_sample_moving`."""

    __slots__ = ("_final", "circle_direction", "circle_radius_m", "duration_s", "kind")

    def __init__(self, kind: str, duration_s: float, final_pose: Pose) -> None:
        self.kind = kind
        self.duration_s = duration_s  # [s]; 0 for hold
        self.circle_radius_m: float | None = None  # D [m] for circles (the literal compensator needs it)
        self.circle_direction: str | None = None  # "ccw" / "cw" for circles
        self._final = final_pose

    @property
    def final_pose(self) -> Pose:
        """(x_m, y_m, theta_rad) held after the end."""
        return self._final

    def progress(self, t_s: float) -> float:
        """Fraction of the trajectory done at t_s [s], 0..1 (1 for hold)."""
        if self.duration_s <= 0.0 or t_s >= self.duration_s:
            return 1.0
        return max(0.0, t_s / self.duration_s)

    def sample(self, t_s: float, out: Reference | None = None) -> Reference:
        """The reference at t_s [s] since start (clamped to >= 0); fills and returns `out` if given."""
        ref = out if out is not None else Reference()
        # NaN holds the end too; so does any time for a hold, which has no moving part (even t < 0).
        if not t_s < self.duration_s or self.duration_s <= 0.0:
            ref.x_m, ref.y_m, ref.theta_rad = self._final
            ref.v_m_s = 0.0
            ref.omega_rad_s = 0.0
            return ref
        self._sample_moving(t_s if t_s > 0.0 else 0.0, ref)
        return ref

    def _sample_moving(self, t_s: float, ref: Reference) -> None:
        raise NotImplementedError


class _Polyline(Trajectory):
    """Constant speed along straight segments; heading follows each segment (steps at corners)."""

    __slots__ = ("_cum_m", "_headings", "_px", "_py", "_speed", "_ux", "_uy")

    def __init__(self, kind: str, points: tuple[tuple[float, float], ...], speed_m_s: float, theta0_rad: float) -> None:
        px, py, ux, uy, headings, cum = [], [], [], [], [], [0.0]
        heading = theta0_rad
        for (xa, ya), (xb, yb) in itertools.pairwise(points):
            length = math.hypot(xb - xa, yb - ya)
            if not length > 0.0:
                raise TrajectoryError("points: zero-length segment")
            heading = heading + wrap_to_pi(math.atan2(yb - ya, xb - xa) - heading)
            px.append(xa)
            py.append(ya)
            ux.append((xb - xa) / length)
            uy.append((yb - ya) / length)
            headings.append(heading)
            cum.append(cum[-1] + length)
        end = points[-1]
        super().__init__(kind, cum[-1] / speed_m_s, (end[0], end[1], heading))
        self._px, self._py, self._ux, self._uy = tuple(px), tuple(py), tuple(ux), tuple(uy)
        self._headings = tuple(headings)
        self._cum_m = tuple(cum)
        self._speed = speed_m_s

    @property
    def length_m(self) -> float:
        """Total path length [m]."""
        return self._cum_m[-1]

    def _sample_moving(self, t_s: float, ref: Reference) -> None:
        s = self._speed * t_s
        i = bisect.bisect_right(self._cum_m, s) - 1
        i = min(max(i, 0), len(self._headings) - 1)
        along = s - self._cum_m[i]
        ref.x_m = self._px[i] + self._ux[i] * along
        ref.y_m = self._py[i] + self._uy[i] * along
        ref.theta_rad = self._headings[i]
        ref.v_m_s = self._speed
        ref.omega_rad_s = 0.0


class _Circle(Trajectory):
    """Constant speed on a circle: p = c + sign D (sin th, -cos th), th = th0 + sign v t / D."""

    __slots__ = ("_cx", "_cy", "_omega", "_radius", "_sign", "_speed", "_theta0")

    def __init__(
        self, cx: float, cy: float, radius_m: float, speed_m_s: float, sign: float, turns: float, theta0: float
    ) -> None:
        duration = turns * 2.0 * math.pi * radius_m / speed_m_s
        omega = sign * speed_m_s / radius_m
        th_end = theta0 + omega * duration
        final = (cx + sign * radius_m * math.sin(th_end), cy - sign * radius_m * math.cos(th_end), th_end)
        super().__init__("circle", duration, final)
        self.circle_radius_m = radius_m
        self.circle_direction = "ccw" if sign > 0 else "cw"
        self._cx, self._cy, self._radius, self._sign = cx, cy, radius_m, sign
        self._speed, self._omega, self._theta0 = speed_m_s, omega, theta0

    @property
    def centre(self) -> tuple[float, float]:
        """Circle centre (x_m, y_m)."""
        return (self._cx, self._cy)

    def _sample_moving(self, t_s: float, ref: Reference) -> None:
        th = self._theta0 + self._omega * t_s
        d = self._sign * self._radius
        ref.x_m = self._cx + d * math.sin(th)
        ref.y_m = self._cy - d * math.cos(th)
        ref.theta_rad = th
        ref.v_m_s = self._speed
        ref.omega_rad_s = self._omega


class _Hold(Trajectory):
    """Stay at one pose."""

    __slots__ = ()

    def __init__(self, x_m: float, y_m: float, theta_rad: float) -> None:
        super().__init__("hold", 0.0, (x_m, y_m, theta_rad))


def hold_at(pose: Pose) -> Trajectory:
    """A trajectory that holds `pose` (x_m, y_m, theta_rad) from t = 0."""
    x, y, th = pose
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
        raise TrajectoryError(f"pose: expected finite numbers, got {pose!r}")
    return _Hold(x, y, th)
