"""Trajectory requests (wmr_drive.runtime.trajectory_specs): parsing with named errors, limits,
and building from the robot's pose and speed."""

from __future__ import annotations

import math
from typing import Any

import pytest

from wmr_drive.core.trajectories import MotionLimits
from wmr_drive.runtime.trajectory_specs import (
    PrebuiltWaypoints,
    TrajectoryError,
    TrajectorySpec,
    WaypointsSpec,
    parse_trajectory,
)

PAPER_LINE = {"kind": "line", "start": [0, 0], "end": [10, 10], "speed": 0.1}
ORIGIN = (0.0, 0.0, 0.0)


def test_spec_is_a_trajectory_spec_with_the_parsed_values() -> None:
    spec = parse_trajectory(PAPER_LINE)
    assert isinstance(spec, TrajectorySpec)
    assert spec.speed == 0.1  # type: ignore[attr-defined]
    assert spec.accel is None  # the limits' default applies


def test_the_line_starts_at_the_robot_position_and_speed_unless_given() -> None:
    traj = parse_trajectory({"kind": "line", "end": [3, 5], "speed": 0.5}).build((3.0, 1.0, 0.0), MotionLimits(), 0.2)
    assert traj.duration_s == pytest.approx(8.0 + (0.5 - 0.2) ** 2 / (2 * 0.5 * 0.5) + 0.5 / (2 * 0.5))
    ref = traj.sample(0.0)
    assert (ref.x_m, ref.y_m, ref.v_m_s) == (3.0, 1.0, 0.2)
    assert ref.theta_rad == pytest.approx(math.pi / 2)


def test_accel_sets_the_profile_and_scales_the_turning_acceleration() -> None:
    limits = MotionLimits(accel_m_s2=0.5, angular_speed_rad_s=2.0, angular_accel_rad_s2=1.0)
    spec = parse_trajectory({"kind": "waypoints", "points": [[0, 0], [1, 0], [1, 1]], "speed": 0.2, "accel": 0.25})
    assert spec.motion_limits(limits) == MotionLimits(0.25, 2.0, 0.5)
    traj = spec.build(ORIGIN, limits)
    assert traj.sample(0.0).a_m_s2 == 0.25
    with pytest.raises(TrajectoryError, match=r"^accel: expected at most the acceleration limit 0\.5"):
        parse_trajectory({**PAPER_LINE, "accel": 0.6}, max_accel_m_s2=0.5)
    parse_trajectory({**PAPER_LINE, "accel": 0.5}, max_accel_m_s2=0.5)  # at the limit: ok


def test_a_hold_commanded_on_the_move_decelerates_first_and_a_hold_at_rest_is_static() -> None:
    moving = parse_trajectory({"kind": "hold"}).build((1.0, 0.0, 0.0), MotionLimits(accel_m_s2=0.5), 0.3, 0.0)
    assert moving.duration_s == pytest.approx(0.6)
    assert moving.final_pose == pytest.approx((1.0 + 0.3**2 / (2 * 0.5), 0.0, 0.0))
    still = parse_trajectory({"kind": "hold"}).build((4.0, 5.0, 6.0))
    assert (still.final_pose, still.duration_s) == ((4.0, 5.0, 6.0), 0.0)
    posed = parse_trajectory({"kind": "hold", "pose": [1, 2, 0.5 + 2 * math.pi]}).build((0.0, 0.0, 0.4))
    assert posed.final_pose == pytest.approx((1.0, 2.0, 0.5))  # on the robot's branch


def test_prebuilt_waypoints_apply_the_start_speed_when_started() -> None:
    spec = parse_trajectory({"kind": "waypoints", "points": [[0, 0], [2, 0], [2, 2]], "speed": 0.2})
    assert isinstance(spec, WaypointsSpec)
    pre = PrebuiltWaypoints(spec, 0.0, MotionLimits())
    assert pre.build(ORIGIN).sample(0.0).v_m_s == 0.0
    moving = pre.build(ORIGIN, MotionLimits(), 0.15)
    assert moving.sample(0.0).v_m_s == 0.15
    direct = spec.build(ORIGIN, MotionLimits(), 0.15)
    assert moving.duration_s == pytest.approx(direct.duration_s)
    assert moving.sample(12.0) == direct.sample(12.0)


def test_a_circle_by_centre_faster_than_the_yaw_limit_is_rejected_when_built() -> None:
    spec = parse_trajectory({"kind": "circle", "centre": [0, 0.1], "speed": 1.0})
    with pytest.raises(TrajectoryError, match=r"^centre: speed/radius = 10 rad/s exceeds"):
        spec.build(ORIGIN, MotionLimits(angular_speed_rad_s=6.0))


def test_speed_error_message_names_the_field_and_the_value() -> None:
    with pytest.raises(TrajectoryError) as info:
        parse_trajectory({"kind": "line", "end": [1, 1], "speed": -1})
    assert str(info.value) == "speed: expected a finite number > 0, got -1"


BAD: list[tuple[dict[str, Any], str]] = [
    ({"kind": "line", "end": [1, 1], "speed": 0}, "speed:"),
    ({"kind": "line", "end": [1, 1], "speed": math.nan}, "speed:"),
    ({"kind": "line", "end": [1, 1], "speed": math.inf}, "speed:"),
    ({"kind": "line", "end": [1, 1], "speed": "fast"}, "speed:"),
    ({"kind": "line", "end": [1, 1], "speed": True}, "speed:"),
    ({"kind": "line", "end": [1, 1]}, "speed:"),
    ({"kind": "line", "end": [math.nan, 1], "speed": 0.1}, "end[0]:"),
    ({"kind": "line", "end": [1], "speed": 0.1}, "end:"),
    ({"kind": "line", "start": [1, math.inf], "end": [1, 1], "speed": 0.1}, "start[1]:"),
    ({"kind": "line", "start": [1, 1], "end": [1, 1], "speed": 0.1}, "end:"),
    ({"kind": "line", "end": [1, 1], "speed": 0.1, "sped": 1}, "sped:"),
    ({"kind": "line", "end": [1, 1], "speed": 0.1, "accel": 0}, "accel:"),
    ({"kind": "line", "end": [1, 1], "speed": 0.1, "accel": math.nan}, "accel:"),
    ({"kind": "line", "end": [1, 1], "speed": 0.1, "accel": "slow"}, "accel:"),
    ({"kind": "spiral", "speed": 0.1}, "kind:"),
    ({"speed": 0.1}, "kind:"),
    ({"kind": "circle", "radius": 0, "speed": 0.1}, "radius:"),
    ({"kind": "circle", "radius": -2, "speed": 0.1}, "radius:"),
    ({"kind": "circle", "speed": 0.1}, "radius:"),
    ({"kind": "circle", "radius": 1, "centre": [0, 0], "speed": 0.1}, "radius:"),
    ({"kind": "circle", "centre": [0, math.nan], "speed": 0.1}, "centre[1]:"),
    ({"kind": "circle", "radius": 2, "speed": 0.1, "direction": "up"}, "direction:"),
    ({"kind": "circle", "radius": 2, "speed": 0.1, "turns": 0}, "turns:"),
    ({"kind": "circle", "radius": 2, "speed": 0.1, "turns": math.inf}, "turns:"),
    ({"kind": "circle", "radius": 2, "speed": 0.1, "accel": -1}, "accel:"),
    ({"kind": "waypoints", "points": [[0, 0]], "speed": 0.1}, "points:"),
    ({"kind": "waypoints", "points": [[0, 0], [1, 0], [1, 0]], "speed": 0.1}, "points[2]:"),
    ({"kind": "waypoints", "points": [[0, 0], [1, "x"]], "speed": 0.1}, "points[1][1]:"),
    ({"kind": "waypoints", "points": [[0, 0], [1, math.nan]], "speed": 0.1}, "points[1][1]:"),
    ({"kind": "hold", "pose": [0, 0, math.inf]}, "pose[2]:"),
    ({"kind": "hold", "pose": [0, 0]}, "pose:"),
    ({"kind": "hold", "accel": 0}, "accel:"),
]


@pytest.mark.parametrize(("mapping", "field"), BAD, ids=[f"{i}-{f}" for i, (_, f) in enumerate(BAD)])
def test_each_bad_value_is_rejected_with_the_field_named(mapping: dict[str, Any], field: str) -> None:
    with pytest.raises(TrajectoryError) as info:
        parse_trajectory(mapping)
    assert str(info.value).startswith(field), str(info.value)


def test_speed_above_the_limit_is_rejected() -> None:
    with pytest.raises(TrajectoryError, match=r"^speed: .*1\.5"):
        parse_trajectory({"kind": "line", "end": [1, 1], "speed": 2.0}, max_speed_m_s=1.5)
    parse_trajectory({"kind": "line", "end": [1, 1], "speed": 1.5}, max_speed_m_s=1.5)  # at the limit: ok


def test_a_circle_faster_than_the_yaw_limit_is_rejected_naming_the_radius() -> None:
    with pytest.raises(TrajectoryError, match=r"^radius: speed/radius = 2 rad/s exceeds the yaw-rate limit 1 rad/s"):
        parse_trajectory({"kind": "circle", "radius": 0.5, "speed": 1.0}, max_angular_speed_rad_s=1.0)


def test_too_many_waypoints_are_rejected_before_conversion() -> None:
    points = [[float(i), 0.0] for i in range(11)]
    with pytest.raises(TrajectoryError, match=r"^points: expected at most 10 points, got 11"):
        parse_trajectory({"kind": "waypoints", "points": points, "speed": 1.0}, max_waypoints=10)


def test_a_non_mapping_is_rejected() -> None:
    with pytest.raises(TrajectoryError, match="mapping"):
        parse_trajectory([1, 2])  # type: ignore[arg-type]


def test_a_line_ending_at_the_robot_is_rejected_when_built() -> None:
    spec = parse_trajectory({"kind": "line", "end": [1, 2], "speed": 0.1})
    with pytest.raises(TrajectoryError, match=r"^end:"):
        spec.build((1.0, 2.0, 0.0))


def test_trajectory_error_is_a_value_error() -> None:
    assert issubclass(TrajectoryError, ValueError)
