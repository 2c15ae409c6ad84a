"""JSON schemas of the Foxglove channels: Foxglove's well-known types and the daemon's own payloads.

Every channel is JSON (`message_encoding: json`, `schema_encoding: jsonschema`), which Foxglove
reads for its well-known schemas (it goes by the schema name, e.g. ``foxglove.PoseInFrame``) and
shows field by field for ours. The well-known schemas below list the fields we send, with the
types and required lists of Foxglove's published JSON schemas; ours are generated from the
msgspec structs of `telemetry.schema` (the same payloads as the Zenoh keys), `$ref`s inlined.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import msgspec

from wmr_drive.telemetry import schema


@dataclass(frozen=True)
class ChannelSpec:
    """One channel: topic, schema name and the JSON schema (bytes, as MCAP and Foxglove carry it)."""

    topic: str
    schema_name: str
    schema: dict[str, Any]

    @property
    def schema_bytes(self) -> bytes:
        return msgspec.json.encode(self.schema)


def _num() -> dict[str, Any]:
    return {"type": "number"}


def _obj(title: str | None, **props: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {"type": "object", "properties": props, "required": list(props)}
    if title is not None:
        out = {"title": title, **out}
    return out


def _array(items: dict[str, Any]) -> dict[str, Any]:
    return {"type": "array", "items": items}


def _time() -> dict[str, Any]:
    return {"type": "object", "title": "time", "properties": {
        "sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}


def _duration() -> dict[str, Any]:
    return {"type": "object", "title": "duration", "properties": {
        "sec": {"type": "integer"}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}


def _vector3(title: str = "foxglove.Vector3") -> dict[str, Any]:
    return _obj(title, x=_num(), y=_num(), z=_num())


def _quaternion() -> dict[str, Any]:
    return _obj("foxglove.Quaternion", x=_num(), y=_num(), z=_num(), w=_num())


def _pose() -> dict[str, Any]:
    return _obj("foxglove.Pose", position=_vector3(), orientation=_quaternion())


def _color() -> dict[str, Any]:
    return _obj("foxglove.Color", r=_num(), g=_num(), b=_num(), a=_num())


def pose_in_frame_schema() -> dict[str, Any]:
    return _obj("foxglove.PoseInFrame", timestamp=_time(), frame_id={"type": "string"}, pose=_pose())


def frame_transform_schema() -> dict[str, Any]:
    return _obj("foxglove.FrameTransform", timestamp=_time(), parent_frame_id={"type": "string"},
                child_frame_id={"type": "string"}, translation=_vector3(), rotation=_quaternion())


def _line_primitive() -> dict[str, Any]:
    line_type = {"title": "foxglove.LineType", "oneOf": [
        {"title": "LINE_STRIP", "const": 0}, {"title": "LINE_LOOP", "const": 1}, {"title": "LINE_LIST", "const": 2}]}
    return _obj("foxglove.LinePrimitive", type=line_type, pose=_pose(), thickness=_num(),
                scale_invariant={"type": "boolean"}, points=_array(_vector3("foxglove.Point3")), color=_color(),
                colors=_array(_color()), indices=_array({"type": "integer", "minimum": 0}))


# The SceneEntity primitives we never send; each is an (always empty) array of objects.
UNUSED_PRIMITIVES = ("arrows", "cubes", "spheres", "cylinders", "triangles", "texts", "models")


def scene_update_schema() -> dict[str, Any]:
    deletion_type = {"title": "foxglove.SceneEntityDeletionType", "oneOf": [
        {"title": "MATCHING_ID", "const": 0}, {"title": "ALL", "const": 1}]}
    deletion = _obj("foxglove.SceneEntityDeletion", timestamp=_time(), type=deletion_type, id={"type": "string"})
    unused = {name: _array({"type": "object"}) for name in UNUSED_PRIMITIVES}
    entity = _obj(
        "foxglove.SceneEntity", timestamp=_time(), frame_id={"type": "string"}, id={"type": "string"},
        lifetime=_duration(), frame_locked={"type": "boolean"},
        metadata=_array(_obj("foxglove.KeyValuePair", key={"type": "string"}, value={"type": "string"})),
        lines=_array(_line_primitive()), **unused,
    )
    return _obj("foxglove.SceneUpdate", deletions=_array(deletion), entities=_array(entity))


def _inline(node: Any, defs: dict[str, Any]) -> Any:
    if isinstance(node, dict):
        ref = node.get("$ref")
        if isinstance(ref, str):
            return _inline(defs[ref.rsplit("/", 1)[-1]], defs)
        return {k: _inline(v, defs) for k, v in node.items()}
    if isinstance(node, list):
        return [_inline(v, defs) for v in node]
    return node


def struct_schema(kind: type, name: str) -> dict[str, Any]:
    """The JSON schema of a msgspec struct with every `$ref` inlined, titled `name`."""
    raw = msgspec.json.schema(kind)
    defs = raw.pop("$defs", {})
    body = _inline(raw, defs)
    body.pop("title", None)
    return {"title": name, **body}


class Truth(msgspec.Struct, frozen=True, kw_only=True):
    """The simulator's true pose (simulate logs only), beside the odometry's estimate."""

    t: float  # s, the cycle's time stamp
    seq: int
    true_x_m: float
    true_y_m: float
    true_theta_rad: float


TF_TOPIC = "/tf"
POSE_TOPIC = "/pose"
REFERENCE_POSE_TOPIC = "/reference_pose"
REFERENCE_PATH_TOPIC = "/path/reference"
DRIVEN_PATH_TOPIC = "/path/driven"
ODOMETRY_TOPIC = "/odometry"
ERRORS_TOPIC = "/errors"
WHEELS_TOPIC = "/wheels"
STATUS_TOPIC = "/status"
TRUTH_TOPIC = "/truth"


def channel_specs(with_truth: bool = False) -> list[ChannelSpec]:
    """Every channel the daemon serves (and `record`/`simulate` write), in a fixed order."""
    specs = [
        ChannelSpec(TF_TOPIC, "foxglove.FrameTransform", frame_transform_schema()),
        ChannelSpec(POSE_TOPIC, "foxglove.PoseInFrame", pose_in_frame_schema()),
        ChannelSpec(REFERENCE_POSE_TOPIC, "foxglove.PoseInFrame", pose_in_frame_schema()),
        ChannelSpec(REFERENCE_PATH_TOPIC, "foxglove.SceneUpdate", scene_update_schema()),
        ChannelSpec(DRIVEN_PATH_TOPIC, "foxglove.SceneUpdate", scene_update_schema()),
        ChannelSpec(ODOMETRY_TOPIC, "wmr_drive.Pose", struct_schema(schema.Pose, "wmr_drive.Pose")),
        ChannelSpec(ERRORS_TOPIC, "wmr_drive.Errors", struct_schema(schema.Errors, "wmr_drive.Errors")),
        ChannelSpec(WHEELS_TOPIC, "wmr_drive.Wheels", struct_schema(schema.Wheels, "wmr_drive.Wheels")),
        ChannelSpec(STATUS_TOPIC, "wmr_drive.Status", struct_schema(schema.Status, "wmr_drive.Status")),
    ]
    if with_truth:
        specs.append(ChannelSpec(TRUTH_TOPIC, "wmr_drive.Truth", struct_schema(Truth, "wmr_drive.Truth")))
    return specs
