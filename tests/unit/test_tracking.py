"""Tracking errors (docs/controllers.md §5), hand-derived in the robot frame."""

from __future__ import annotations

import math

import pytest

from wmr_drive.core.tracking import TrackingErrors, tracking_errors
from wmr_drive.core.trajectories import Reference


def test_errors_of_a_robot_facing_x_are_the_world_offsets() -> None:
    err = tracking_errors(0.0, 0.0, 0.0, Reference(1.0, 2.0, 0.5))
    assert err.along_track_m == pytest.approx(1.0)  # reference 1 m ahead: robot behind, positive
    assert err.cross_track_m == pytest.approx(2.0)  # reference 2 m to the left: positive
    assert err.distance_m == pytest.approx(math.sqrt(5.0))
    assert err.heading_rad == pytest.approx(0.5)


def test_errors_rotate_with_the_robot_heading() -> None:
    err = tracking_errors(1.0, 1.0, math.pi / 2, Reference(2.0, 3.0, math.pi / 2))
    # Delta = (1, 2); facing +y: along = sin(90) * 2 = 2, cross = -sin(90) * 1 = -1 (to the right).
    assert err.along_track_m == pytest.approx(2.0)
    assert err.cross_track_m == pytest.approx(-1.0)
    assert err.heading_rad == pytest.approx(0.0)


def test_heading_error_is_wrapped_to_minus_pi_pi() -> None:
    err = tracking_errors(0.0, 0.0, -3.0, Reference(0.0, 0.0, 3.0))
    assert err.heading_rad == pytest.approx(6.0 - 2 * math.pi)  # 6 rad apart = -0.283 rad the short way
    err = tracking_errors(0.0, 0.0, 0.0, Reference(0.0, 0.0, 20 * math.pi + 0.1))
    assert err.heading_rad == pytest.approx(0.1)


def test_errors_fill_the_given_output() -> None:
    out = TrackingErrors()
    assert tracking_errors(0.0, 0.0, 0.0, Reference(3.0, 4.0, 0.0), out) is out
    assert out.distance_m == pytest.approx(5.0)
