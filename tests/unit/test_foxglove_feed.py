"""The Foxglove channels' messages built from samples: fields, paths in bounded entities, schemas."""

from __future__ import annotations

import json
import math
from pathlib import Path

import msgspec
import pytest

from wmr_drive.runtime.api import CycleSample
from wmr_drive.telemetry import foxglove_schemas as fs
from wmr_drive.telemetry.foxglove_feed import FoxgloveFeed, PathTrace


def _sample(seq: int, x: float, y: float, state: str = "TRACKING", **kw: float) -> CycleSample:
    return CycleSample(seq=seq, wall_time_s=1_700_000_000.0 + seq * 0.25, x_m=x, y_m=y, theta_rad=1.0,
                       x_ref_m=x + 0.1, y_ref_m=y, theta_ref_rad=0.5, state=state, **kw)


def _points(update: bytes) -> list[list[tuple[float, float]]]:
    msg = json.loads(update)
    return [[(p["x"], p["y"]) for p in e["lines"][0]["points"]] for e in msg["entities"]]


def test_a_sample_gives_transform_poses_and_the_zenoh_payloads() -> None:
    feed = FoxgloveFeed("map_odom", "robot")
    s = _sample(3, 1.5, -0.5, v_m_s=0.2, right_angle_rad=4.0)
    msgs = {topic: json.loads(payload) for topic, payload in feed.sample_messages(s)}
    assert set(msgs) == {fs.TF_TOPIC, fs.POSE_TOPIC, fs.REFERENCE_POSE_TOPIC, fs.REFERENCE_PATH_TOPIC,
                         fs.DRIVEN_PATH_TOPIC, fs.ODOMETRY_TOPIC, fs.ERRORS_TOPIC, fs.WHEELS_TOPIC}
    stamp = {"sec": 1_700_000_000, "nsec": 750_000_000}
    tf = msgs[fs.TF_TOPIC]
    assert (tf["timestamp"], tf["parent_frame_id"], tf["child_frame_id"]) == (stamp, "map_odom", "robot")
    assert tf["translation"] == {"x": 1.5, "y": -0.5, "z": 0.0}
    assert tf["rotation"] == {"x": 0.0, "y": 0.0, "z": math.sin(0.5), "w": math.cos(0.5)}
    pose = msgs[fs.POSE_TOPIC]
    assert (pose["timestamp"], pose["frame_id"]) == (stamp, "map_odom")
    assert pose["pose"]["position"] == tf["translation"] and pose["pose"]["orientation"] == tf["rotation"]
    ref = msgs[fs.REFERENCE_POSE_TOPIC]["pose"]
    assert ref["position"]["x"] == pytest.approx(1.6) and ref["orientation"]["z"] == math.sin(0.25)
    assert msgs[fs.ODOMETRY_TOPIC]["v_m_s"] == 0.2 and msgs[fs.ODOMETRY_TOPIC]["seq"] == 3
    assert msgs[fs.WHEELS_TOPIC]["right"]["angle_rad"] == 4.0
    assert msgs[fs.ERRORS_TOPIC]["x_ref_m"] == pytest.approx(1.6)


def test_every_message_validates_against_its_channel_schema_types() -> None:
    """Each payload has every property its schema lists as required (recursively, for objects)."""
    specs = {s.topic: s.schema for s in fs.channel_specs()}
    feed = FoxgloveFeed()

    def check(value: object, schema: dict[str, object], where: str) -> None:
        if schema.get("type") == "object" and "properties" in schema:
            assert isinstance(value, dict), where
            for name in schema.get("required", []):  # type: ignore[attr-defined]
                assert name in value, f"{where}.{name}"
            for name, sub in schema["properties"].items():  # type: ignore[attr-defined]
                if name in value:
                    check(value[name], sub, f"{where}.{name}")
        elif schema.get("type") == "array":
            assert isinstance(value, list), where
            for k, item in enumerate(value):
                check(item, schema["items"], f"{where}[{k}]")  # type: ignore[arg-type]
        elif schema.get("type") == "number":
            assert isinstance(value, int | float), where
        elif schema.get("type") == "integer":
            assert isinstance(value, int), where

    for topic, payload in feed.sample_messages(_sample(1, 0.0, 0.0)):
        check(json.loads(payload), specs[topic], topic)


def test_a_path_keeps_points_a_minimum_step_apart_in_bounded_entities() -> None:
    trace = PathTrace("driven", "odom", (0, 0, 1, 1), 0.02, min_step_m=1.0, chunk_points=4, max_chunks=3,
                      jump_m=10.0)
    assert trace.add(0.0, 0.0)
    assert not trace.add(0.5, 0.0)  # closer than min_step_m: nothing new to draw
    for k in range(1, 4):
        assert trace.add(float(k), 0.0)
    assert _points(trace.update(0.0)) == [[(0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (3.0, 0.0)]]
    assert trace.add(4.0, 0.0)
    growing = _points(trace.update(0.0))
    assert growing == [[(3.0, 0.0), (4.0, 0.0)]]  # a new entity starting at the last point: no gap
    for k in range(5, 12):
        trace.add(float(k), 0.0)
    update = json.loads(trace.update(0.0))
    assert [d["id"] for d in update["deletions"]] == ["driven/0"]  # beyond max_chunks: oldest deleted
    assert update["entities"][0]["id"] == "driven/3"
    assert [e["id"] for e in json.loads(trace.snapshot(0.0))["entities"]] == ["driven/1", "driven/2", "driven/3"]
    assert json.loads(trace.snapshot(0.0))["deletions"] == []  # a deletion is sent once


def test_a_jump_or_a_new_trajectory_starts_a_new_line() -> None:
    trace = PathTrace("p", "odom", (1, 1, 1, 1), 0.01, jump_m=0.5)
    trace.add(0.0, 0.0)
    trace.add(0.1, 0.0)
    trace.add(5.0, 5.0)  # a pose reset: no line across it
    assert _points(trace.snapshot(0.0)) == [[(0.0, 0.0), (0.1, 0.0)], [(5.0, 5.0)]]
    trace.break_line()
    trace.add(5.1, 5.0)
    assert len(_points(trace.snapshot(0.0))) == 3
    assert not trace.add(math.nan, 0.0)


def test_the_reference_path_grows_only_while_tracking_and_replay_sends_both_paths() -> None:
    feed = FoxgloveFeed()
    topics = [t for t, _ in feed.sample_messages(_sample(1, 0.0, 0.0, state="TELEOP"))]
    assert fs.REFERENCE_PATH_TOPIC not in topics and fs.DRIVEN_PATH_TOPIC in topics
    assert [t for t, _ in feed.replay()] == [fs.DRIVEN_PATH_TOPIC]
    for k in range(2, 5):
        feed.sample_messages(_sample(k, 0.125 * k, 0.0))
    feed.sample_messages(_sample(5, 0.625, 0.0, state="IDLE"))
    for k in range(6, 8):
        feed.sample_messages(_sample(k, 0.125 * k, 0.25))  # a second trajectory: its own line
    replay = dict(feed.replay())
    reference = _points(replay[fs.REFERENCE_PATH_TOPIC])  # the reference runs 0.1 m ahead in x
    assert reference == [[(0.25 + 0.1, 0.0), (0.375 + 0.1, 0.0), (0.5 + 0.1, 0.0)],
                         [(0.75 + 0.1, 0.25), (0.875 + 0.1, 0.25)]]
    assert sum(len(p) for p in _points(replay[fs.DRIVEN_PATH_TOPIC])) == 7


def test_schemas_are_titled_with_their_names_and_have_no_refs() -> None:
    for spec in fs.channel_specs(with_truth=True):
        assert spec.schema["title"] == spec.schema_name and spec.schema["type"] == "object"
        assert b"$ref" not in spec.schema_bytes
        assert msgspec.json.decode(spec.schema_bytes) == spec.schema
    odometry = fs.struct_schema(fs.schema.Pose, "wmr_drive.Pose")
    assert set(odometry["required"]) == {"t", "seq", "x_m", "y_m", "theta_rad", "v_m_s", "omega_rad_s"}


def test_the_shipped_layout_shows_only_channels_and_fields_we_serve() -> None:
    """docs/foxglove-layout.json: every topic and message path it names exists in our schemas."""
    layout = json.loads((Path(__file__).resolve().parents[2] / "docs" / "foxglove-layout.json").read_text())
    specs = {s.topic: s.schema for s in fs.channel_specs()}

    def resolves(path: str) -> bool:
        topic, _, fields = path.partition(".")
        node: dict[str, object] | None = specs.get(topic)
        for name in fields.split(".") if fields else []:
            props = node.get("properties", {}) if node else {}
            node = props.get(name) if isinstance(props, dict) else None  # type: ignore[assignment]
        return node is not None

    panels = layout["configById"]
    three_d = next(v for k, v in panels.items() if k.startswith("3D!"))
    assert {"/path/reference", "/path/driven", "/pose"} <= set(three_d["topics"])
    assert all(resolves(topic) for topic in three_d["topics"])
    plotted = [p["value"] for k, v in panels.items() if k.startswith("Plot!") for p in v["paths"]]
    assert {"/errors.along_track_m", "/errors.cross_track_m", "/wheels.right.rad_s", "/wheels.left.rad_s"} <= set(
        plotted)
    assert all(resolves(path) for path in plotted), [p for p in plotted if not resolves(p)]
    raw = [v["topicPath"] for k, v in panels.items() if k.startswith("RawMessages!")]
    assert raw == ["/status"]

    def leaves(node: object) -> list[str]:
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])  # type: ignore[index]

    assert sorted(leaves(layout["layout"])) == sorted(panels)
