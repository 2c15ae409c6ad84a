"""Reference trajectories (spec §4): parsing with named errors, building, sampling."""

from __future__ import annotations

import math
from typing import Any

import pytest

from wmr_drive.core.trajectories import (
    Reference,
    TrajectoryError,
    TrajectorySpec,
    hold_at,
    parse_trajectory,
)

PAPER_LINE = {"kind": "line", "start": [0, 0], "end": [10, 10], "speed": 0.1}
ORIGIN = (0.0, 0.0, 0.0)


def test_paper_line_runs_the_diagonal_at_0_1_m_s_for_141_s() -> None:
    traj = parse_trajectory(PAPER_LINE).build(ORIGIN)
    assert traj.kind == "line"
    assert traj.duration_s == pytest.approx(100 * math.sqrt(2))  # |(10, 10)| / 0.1 = 141.42 s
    assert traj.circle_radius_m is None
    ref = traj.sample(50.0)
    assert ref.x_m == pytest.approx(5.0 / math.sqrt(2))  # 0.1 m/s * 50 s = 5 m along 45 deg
    assert ref.y_m == pytest.approx(5.0 / math.sqrt(2))
    assert ref.theta_rad == pytest.approx(math.pi / 4)
    assert (ref.v_m_s, ref.omega_rad_s) == (0.1, 0.0)
    assert traj.progress(traj.duration_s / 2) == pytest.approx(0.5)


def test_after_the_end_the_reference_holds_the_final_pose_at_zero_speed() -> None:
    traj = parse_trajectory(PAPER_LINE).build(ORIGIN)
    ref = traj.sample(1000.0)
    assert (ref.x_m, ref.y_m) == (10.0, 10.0)
    assert ref.theta_rad == pytest.approx(math.pi / 4)
    assert (ref.v_m_s, ref.omega_rad_s) == (0.0, 0.0)
    assert traj.progress(1000.0) == 1.0
    start = traj.sample(-5.0)  # before the start: clamped to t = 0
    assert (start.x_m, start.y_m) == (0.0, 0.0)


def test_sample_fills_the_given_reference_without_allocating() -> None:
    traj = parse_trajectory(PAPER_LINE).build(ORIGIN)
    out = Reference()
    assert traj.sample(10.0, out) is out
    assert out.x_m == pytest.approx(1.0 / math.sqrt(2))


def test_line_without_start_begins_at_the_robot_position() -> None:
    traj = parse_trajectory({"kind": "line", "end": [3, 5], "speed": 0.5}).build((3.0, 1.0, 0.0))
    assert traj.duration_s == pytest.approx(8.0)  # 4 m at 0.5 m/s
    assert traj.sample(0.0).theta_rad == pytest.approx(math.pi / 2)


def test_heading_is_put_on_the_branch_of_the_start_heading() -> None:
    traj = parse_trajectory(PAPER_LINE).build((0.0, 0.0, 4 * math.pi + 0.1))
    assert traj.sample(1.0).theta_rad == pytest.approx(4 * math.pi + math.pi / 4)


def test_ccw_circle_starts_tangent_with_the_centre_on_the_left() -> None:
    spec = {"kind": "circle", "radius": 2.0, "speed": 0.1, "direction": "ccw", "turns": 1}
    traj = parse_trajectory(spec).build(ORIGIN)
    assert traj.circle_radius_m == 2.0
    assert traj.circle_direction == "ccw"
    assert traj.duration_s == pytest.approx(40 * math.pi)  # 2 pi * 2 m / 0.1 m/s = 125.66 s
    start = traj.sample(0.0)
    assert (start.x_m, start.y_m, start.theta_rad) == pytest.approx((0.0, 0.0, 0.0), abs=1e-15)
    quarter = traj.sample(10 * math.pi)  # a quarter turn: pi/2 * 2 m / 0.1 m/s
    # Centre (0, 2): a quarter turn ccw from (0, 0) heading +x reaches (2, 2) heading +y.
    assert (quarter.x_m, quarter.y_m, quarter.theta_rad) == pytest.approx((2.0, 2.0, math.pi / 2))
    assert quarter.omega_rad_s == pytest.approx(0.05)  # v / D
    end = traj.sample(1e4)
    assert end.theta_rad == pytest.approx(2 * math.pi)  # unwrapped: one full turn
    assert (end.x_m, end.y_m) == pytest.approx((0.0, 0.0), abs=1e-12)


def test_cw_circle_has_its_centre_on_the_right_and_negative_omega() -> None:
    traj = parse_trajectory({"kind": "circle", "radius": 2.0, "speed": 0.1, "direction": "cw"}).build(
        (1.0, 1.0, math.pi / 2)
    )
    # Heading +y from (1, 1): centre on the right at (3, 1); a quarter turn cw reaches (3, 3) heading +x.
    quarter = traj.sample(10 * math.pi)
    assert (quarter.x_m, quarter.y_m, quarter.theta_rad) == pytest.approx((3.0, 3.0, 0.0), abs=1e-12)
    assert quarter.omega_rad_s == pytest.approx(-0.05)


def test_circle_by_centre_passes_through_the_robot_position() -> None:
    traj = parse_trajectory({"kind": "circle", "centre": [0, 1], "speed": 0.1, "turns": 0.5}).build(ORIGIN)
    assert traj.circle_radius_m == pytest.approx(1.0)
    half = traj.sample(traj.duration_s - 1e-9)
    assert (half.x_m, half.y_m) == pytest.approx((0.0, 2.0), abs=1e-8)  # half a turn ccw about (0, 1)


def test_waypoints_follow_each_segment_with_its_heading() -> None:
    traj = parse_trajectory({"kind": "waypoints", "points": [[0, 0], [2, 0], [2, 2]], "speed": 0.2}).build(ORIGIN)
    assert traj.duration_s == pytest.approx(20.0)  # 4 m at 0.2 m/s
    first = traj.sample(5.0)  # 1 m along the first segment
    assert (first.x_m, first.y_m, first.theta_rad) == pytest.approx((1.0, 0.0, 0.0))
    second = traj.sample(15.0)  # 3 m: 1 m up the second segment
    assert (second.x_m, second.y_m, second.theta_rad) == pytest.approx((2.0, 1.0, math.pi / 2))
    assert second.omega_rad_s == 0.0


def test_waypoint_headings_stay_continuous_around_a_square() -> None:
    points = [[0, 0], [1, 0], [1, 1], [0, 1], [0, 0], [1, 0]]
    traj = parse_trajectory({"kind": "waypoints", "points": points, "speed": 1.0}).build(ORIGIN)
    # Five segments turning left by pi/2 each time: headings 0, pi/2, pi, 3pi/2, 2pi.
    assert traj.sample(4.5).theta_rad == pytest.approx(2 * math.pi)


def test_hold_keeps_its_pose_and_defaults_to_the_start_pose() -> None:
    held = parse_trajectory({"kind": "hold", "pose": [1, 2, 0.5]}).build(ORIGIN)
    ref = held.sample(3.0)
    assert (ref.x_m, ref.y_m, ref.theta_rad, ref.v_m_s) == (1.0, 2.0, 0.5, 0.0)
    assert held.duration_s == 0.0
    assert held.progress(0.0) == 1.0
    here = parse_trajectory({"kind": "hold"}).build((4.0, 5.0, 6.0))
    assert here.final_pose == (4.0, 5.0, 6.0)
    assert hold_at((1.0, 1.0, 1.0)).sample(0.0).theta_rad == 1.0


def test_spec_is_a_trajectory_spec_with_the_parsed_values() -> None:
    spec = parse_trajectory(PAPER_LINE)
    assert isinstance(spec, TrajectorySpec)
    assert spec.speed == 0.1  # type: ignore[attr-defined]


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
    ({"kind": "waypoints", "points": [[0, 0]], "speed": 0.1}, "points:"),
    ({"kind": "waypoints", "points": [[0, 0], [1, 0], [1, 0]], "speed": 0.1}, "points[2]:"),
    ({"kind": "waypoints", "points": [[0, 0], [1, "x"]], "speed": 0.1}, "points[1][1]:"),
    ({"kind": "waypoints", "points": [[0, 0], [1, math.nan]], "speed": 0.1}, "points[1][1]:"),
    ({"kind": "hold", "pose": [0, 0, math.inf]}, "pose[2]:"),
    ({"kind": "hold", "pose": [0, 0]}, "pose:"),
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
