"""Trapezoidal speed profiles (wmr_drive.core.profile): no speed step, never more than `accel`."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wmr_drive.core.profile import TrapezoidProfile


def _sampled(p: TrapezoidProfile, dt: float = 1e-3) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(0.0, p.duration_s + 0.5, dt)
    s, v, a = (np.array(col) for col in zip(*(p.sample(float(x)) for x in t), strict=True))
    return t, s, v, a


@pytest.mark.parametrize(
    ("length", "v0", "v_max", "accel"),
    [(14.142, 0.0, 0.1, 0.5), (0.004, 0.0, 0.1, 0.5), (2.0, 0.3, 0.1, 0.5), (2.0, 0.05, 0.2, 0.5),
     (1.0, 0.0, 1.5, 0.5)],
    ids=["paper-line", "triangle", "start-above-cruise", "start-moving", "long-ramp"],
)
def test_speed_is_continuous_within_accel_and_the_profile_ends_at_rest_at_the_length(
    length: float, v0: float, v_max: float, accel: float
) -> None:
    p = TrapezoidProfile(length, v0, v_max, accel)
    dt = 1e-3
    _, s, v, a = _sampled(p, dt)
    assert v[0] == pytest.approx(v0)
    assert np.all(np.abs(np.diff(v)) <= accel * dt * (1 + 1e-9))  # no step, never more than accel
    assert np.all(np.abs(a) <= accel * (1 + 1e-12))
    assert np.all(v <= max(v0, v_max) + 1e-12) and np.all(v >= 0.0)
    assert np.all(np.diff(s) >= -1e-15)  # never backwards
    # ds/dt = v: the mid-point rule integrates a piecewise-linear speed exactly, except across a
    # phase change inside a step (second order there).
    assert np.all(np.abs(np.diff(s) - 0.5 * (v[1:] + v[:-1]) * dt) < accel * dt * dt)
    assert p.sample(p.duration_s) == (length, 0.0, 0.0)
    assert s[-1] == length and v[-1] == 0.0


def test_a_long_path_reaches_cruise_and_takes_length_over_speed_plus_speed_over_accel() -> None:
    p = TrapezoidProfile(10.0, 0.0, 0.1, 0.5)
    assert p.peak_speed == 0.1
    assert p.duration_s == pytest.approx(10.0 / 0.1 + 0.1 / 0.5)  # 100.2 s
    s, v, a = p.sample(50.0)
    assert (v, a) == (0.1, 0.0)
    assert s == pytest.approx(0.1 * (50.0 - 0.1 / (2 * 0.5)))  # cruise lags the step by v / (2 a)


def test_a_short_path_is_a_triangle() -> None:
    p = TrapezoidProfile(0.004, 0.0, 0.1, 0.5)
    assert p.peak_speed == pytest.approx(math.sqrt(0.5 * 0.004))  # sqrt(a L) from rest
    assert p.duration_s == pytest.approx(2 * p.peak_speed / 0.5)


def test_starting_above_the_cruise_speed_decelerates_to_it_first() -> None:
    p = TrapezoidProfile(2.0, 0.3, 0.1, 0.5)
    assert p.sample(0.0) == (0.0, 0.3, -0.5)
    assert p.sample(0.4)[1] == pytest.approx(0.1)  # (0.3 - 0.1) / 0.5
    assert p.sample(1.0)[1:] == (0.1, 0.0)


def test_a_path_too_short_to_stop_in_starts_at_the_highest_speed_that_can_stop() -> None:
    p = TrapezoidProfile(0.01, 1.0, 1.0, 0.5)  # stopping from 1 m/s needs 1 m
    assert p.start_speed == pytest.approx(math.sqrt(2 * 0.5 * 0.01))
    assert p.sample(0.0)[2] == -0.5  # braking from the first instant, at accel
    assert p.sample(p.duration_s) == (0.01, 0.0, 0.0)


def test_zero_length_is_at_rest_from_the_start() -> None:
    p = TrapezoidProfile(0.0, 0.0, 1.0, 1.0)
    assert p.duration_s == 0.0
    assert p.sample(0.0) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    ("args", "name"),
    [((-1.0, 0.0, 1.0, 1.0), "length"), ((1.0, math.nan, 1.0, 1.0), "start_speed"),
     ((1.0, 0.0, 0.0, 1.0), "max_speed"), ((1.0, 0.0, 1.0, math.inf), "accel")],
)
def test_bad_arguments_are_rejected_by_name(args: tuple[float, float, float, float], name: str) -> None:
    with pytest.raises(ValueError, match=f"^{name}:"):
        TrapezoidProfile(*args)
