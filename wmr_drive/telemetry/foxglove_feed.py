"""From CycleSamples to the Foxglove channels' JSON messages (live server, `record` and `simulate`).

Per sample: `/tf` (FrameTransform odom -> base_link), `/pose` and `/reference_pose`
(PoseInFrame in odom), `/odometry`, `/errors`, `/wheels` (the Zenoh payloads) and, when the
robot or its reference moved, `/path/driven` and `/path/reference` (SceneUpdate; the reference
path grows while TRACKING only, each trajectory its own line). A path is a
polyline of points at least `min_step_m` apart, split into entities of `chunk_points` points:
an update re-sends only the entity still growing (bounded size whatever the run's length), and
`replay()` sends them all (for a client that subscribes mid-run). The oldest entities are
deleted beyond `max_chunks`; a jump (a pose reset) starts a new entity instead of a long line.
Time stamps are the sample's `wall_time_s` (UNIX time; `simulate` puts its robot time there).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import msgspec

from wmr_drive.runtime.api import CycleSample
from wmr_drive.telemetry import foxglove_schemas as fs
from wmr_drive.telemetry import schema
from wmr_drive.telemetry.ros2 import stamp_of

Message = tuple[str, bytes]  # (topic, JSON payload)
Rgba = tuple[float, float, float, float]
REFERENCE_COLOR: Rgba = (0.55, 0.55, 0.55, 1.0)
DRIVEN_COLOR: Rgba = (0.12, 0.47, 0.95, 1.0)
_IDENTITY = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
_encode = msgspec.json.Encoder().encode


def timestamp(t_s: float) -> dict[str, int]:
    sec, nsec = stamp_of(t_s)
    return {"sec": sec, "nsec": nsec}


def _pose(x_m: float, y_m: float, theta_rad: float) -> dict[str, Any]:
    half = theta_rad / 2.0
    return {"position": {"x": x_m, "y": y_m, "z": 0.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(half), "w": math.cos(half)}}


class PathTrace:
    """One path (the driven track or the reference) as SceneUpdate line-strip entities."""

    def __init__(self, entity_id: str, frame_id: str, color: Rgba, thickness_m: float, *,
                 min_step_m: float = 0.005, chunk_points: int = 128, max_chunks: int = 256,
                 jump_m: float = 1.0) -> None:
        self._id, self._frame, self._thickness_m = entity_id, frame_id, thickness_m
        self._color = dict(zip("rgba", color, strict=True))
        self._min_step_m, self._jump_m = min_step_m, jump_m
        self._chunk_points, self._max_chunks = chunk_points, max_chunks
        self._chunks: deque[tuple[int, list[tuple[float, float]]]] = deque()
        self._next_index = 0
        self._deleted: list[str] = []
        self._broken = False

    def __len__(self) -> int:
        """Points held (a point shared by two entities counts twice)."""
        return sum(len(points) for _, points in self._chunks)

    def _new_chunk(self, first: list[tuple[float, float]]) -> None:
        self._chunks.append((self._next_index, first))
        self._next_index += 1
        while len(self._chunks) > self._max_chunks:
            index, _ = self._chunks.popleft()
            self._deleted.append(f"{self._id}/{index}")

    def break_line(self) -> None:
        """The next point starts a new entity: no line from the last one (a new trajectory)."""
        self._broken = True

    def add(self, x_m: float, y_m: float) -> bool:
        """Append a point if it is far enough from the last one; True if the path changed."""
        if not (math.isfinite(x_m) and math.isfinite(y_m)):
            return False
        if not self._chunks or self._broken:
            self._broken = False
            self._new_chunk([(x_m, y_m)])
            return True
        points = self._chunks[-1][1]
        step_m = math.hypot(x_m - points[-1][0], y_m - points[-1][1])
        if step_m < self._min_step_m:
            return False
        if step_m > self._jump_m:
            self._new_chunk([(x_m, y_m)])  # no line across a pose reset
        elif len(points) >= self._chunk_points:
            self._new_chunk([points[-1], (x_m, y_m)])  # shares its first point: the line stays whole
        else:
            points.append((x_m, y_m))
        return True

    def _entity(self, index: int, points: list[tuple[float, float]], stamp: dict[str, int]) -> dict[str, Any]:
        line = {"type": 0, "pose": _IDENTITY, "thickness": self._thickness_m, "scale_invariant": False,
                "points": [{"x": x, "y": y, "z": 0.0} for x, y in points], "color": self._color,
                "colors": [], "indices": []}
        entity: dict[str, Any] = {
            "timestamp": stamp, "frame_id": self._frame, "id": f"{self._id}/{index}",
            "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False, "metadata": [], "lines": [line],
        }
        entity.update((name, []) for name in fs.UNUSED_PRIMITIVES)
        return entity

    def _deletions(self, stamp: dict[str, int]) -> list[dict[str, Any]]:
        out = [{"timestamp": stamp, "type": 0, "id": entity_id} for entity_id in self._deleted]
        self._deleted.clear()
        return out

    def update(self, t_s: float) -> bytes:
        """A SceneUpdate with the growing entity (and deletions of evicted ones)."""
        stamp = timestamp(t_s)
        index, points = self._chunks[-1]
        return _encode({"deletions": self._deletions(stamp), "entities": [self._entity(index, points, stamp)]})

    def snapshot(self, t_s: float) -> bytes:
        """A SceneUpdate with every entity held."""
        stamp = timestamp(t_s)
        entities = [self._entity(index, points, stamp) for index, points in self._chunks]
        return _encode({"deletions": self._deletions(stamp), "entities": entities})


class FoxgloveFeed:
    """Builds each channel's messages; not thread-safe (one publisher thread per feed)."""

    def __init__(self, odom_frame: str = "odom", base_frame: str = "base_link") -> None:
        self.odom_frame, self.base_frame = odom_frame, base_frame
        self.driven = PathTrace("driven", odom_frame, DRIVEN_COLOR, 0.02)
        self.reference = PathTrace("reference", odom_frame, REFERENCE_COLOR, 0.01)
        self._last_t_s = 0.0
        self._last_state = ""

    def sample_messages(self, s: CycleSample) -> list[Message]:
        t_s = s.wall_time_s
        self._last_t_s = t_s
        stamp = timestamp(t_s)
        pose = _pose(s.x_m, s.y_m, s.theta_rad)
        out: list[Message] = [
            (fs.TF_TOPIC, _encode({"timestamp": stamp, "parent_frame_id": self.odom_frame,
                                   "child_frame_id": self.base_frame, "translation": pose["position"],
                                   "rotation": pose["orientation"]})),
            (fs.POSE_TOPIC, _encode({"timestamp": stamp, "frame_id": self.odom_frame, "pose": pose})),
            (fs.REFERENCE_POSE_TOPIC, _encode({"timestamp": stamp, "frame_id": self.odom_frame,
                                               "pose": _pose(s.x_ref_m, s.y_ref_m, s.theta_ref_rad)})),
        ]
        # The reference path is the trajectories' (outside TRACKING the reference is the pose).
        if s.state == "TRACKING":
            if self._last_state != "TRACKING":
                self.reference.break_line()
            if self.reference.add(s.x_ref_m, s.y_ref_m):
                out.append((fs.REFERENCE_PATH_TOPIC, self.reference.update(t_s)))
        self._last_state = s.state
        if self.driven.add(s.x_m, s.y_m):
            out.append((fs.DRIVEN_PATH_TOPIC, self.driven.update(t_s)))
        out += [
            (fs.ODOMETRY_TOPIC, _encode(schema.pose_of(s))),
            (fs.ERRORS_TOPIC, _encode(schema.errors_of(s))),
            (fs.WHEELS_TOPIC, _encode(schema.wheels_of(s))),
        ]
        return out

    def replay(self) -> list[Message]:
        """Both whole paths (those that have points), stamped with the latest sample's time."""
        return [(topic, trace.snapshot(self._last_t_s))
                for topic, trace in ((fs.REFERENCE_PATH_TOPIC, self.reference), (fs.DRIVEN_PATH_TOPIC, self.driven))
                if len(trace)]

    @staticmethod
    def status_message(status: schema.Status) -> Message:
        return fs.STATUS_TOPIC, _encode(status)

    @staticmethod
    def truth_message(s: CycleSample, true_pose: tuple[float, float, float]) -> Message:
        x, y, th = true_pose
        return fs.TRUTH_TOPIC, _encode(fs.Truth(t=s.wall_time_s, seq=s.seq, true_x_m=x, true_y_m=y, true_theta_rad=th))
