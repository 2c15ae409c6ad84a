"""The clock offset of an unsynchronised fix source (core/localization/clock.py) and its use by the Localizer."""

from __future__ import annotations

import math
import random
from pathlib import Path

import pytest

from wmr_drive.cli.localization_setup import localization_params_from
from wmr_drive.config import ConfigError, load
from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.core.localization import LocalizationParams, Localizer, PoseFix, Prior
from wmr_drive.core.localization.clock import MAX_SOURCES, ClockOffset
from wmr_drive.core.state_machine_types import CommandError
from wmr_drive.runtime.fixes import fix_from_message
from wmr_drive.runtime.localization_view import status_dict

REPO = Path(__file__).resolve().parents[2]

OFFSET_S = 2.0  # the source's clock is 2 s ahead of the loop's


def _feed(clock: ClockOffset, source: str, t_capture_true_s: float, latency_s: float,
          offset_s: float = OFFSET_S) -> float:
    """A fix captured at t_capture_true_s [loop clock], stamped on a clock offset_s ahead, arriving latency_s later."""
    return clock.stamp(source, t_capture_true_s + offset_s, t_capture_true_s + latency_s)


def test_the_stamp_is_capture_plus_the_minimum_over_the_window_less_the_minimum_latency() -> None:
    clock = ClockOffset(window_s=30.0, min_latency_s=0.1)
    rng = random.Random(1)
    latencies = [0.1 + rng.uniform(0.0, 0.05) for _ in range(50)]
    latencies[17] = 0.1  # the quickest one
    stamps = [_feed(clock, "mocap", 0.2 * k, lat) for k, lat in enumerate(latencies)]
    # From the quickest fix on, the estimate is exact: the stamp is the true capture instant.
    for k in range(17, 50):
        assert stamps[k] == pytest.approx(0.2 * k, abs=1e-9)
    # Before it, the minimum so far was larger: stamps late by (minimum so far - 0.1), never early.
    for k in range(17):
        assert 0.0 <= stamps[k] - 0.2 * k <= min(latencies[: k + 1]) - 0.1 + 1e-9
    assert clock.offset_s("mocap") == pytest.approx(-OFFSET_S, abs=1e-9)  # loop minus source
    assert clock.samples("mocap") == 50  # 10 s of fixes, all inside the 30 s window


def test_a_stamp_never_lands_after_its_arrival_minus_the_minimum_latency() -> None:
    clock = ClockOffset(window_s=5.0, min_latency_s=0.05)
    rng = random.Random(2)
    for k in range(200):
        lat = rng.uniform(0.05, 0.3)
        t_arrival = 0.1 * k + lat
        assert clock.stamp("s", 0.1 * k - 7.0, t_arrival) <= t_arrival - 0.05 + 1e-12


def test_each_source_has_its_own_offset() -> None:
    clock = ClockOffset(window_s=30.0)
    for k in range(10):
        _feed(clock, "a", 0.2 * k, 0.1, offset_s=2.0)
        _feed(clock, "b", 0.2 * k, 0.1, offset_s=-0.05)
    assert clock.offset_s("a") == pytest.approx(0.1 - 2.0)  # min_latency 0: the quickest latency stays in
    assert clock.offset_s("b") == pytest.approx(0.1 + 0.05)
    assert clock.samples("a") == clock.samples("b") == 10
    assert clock.last_source == "b" and clock.offset_s() == clock.offset_s("b")
    assert clock.offset_s("unknown") is None and clock.samples("unknown") == 0


def test_old_fixes_leave_the_window_and_so_does_their_minimum() -> None:
    clock = ClockOffset(window_s=10.0)
    _feed(clock, "s", 0.0, 0.1)  # quick, then only slow ones
    for k in range(1, 100):
        _feed(clock, "s", 0.2 * k, 0.3)
        t_arrival = 0.2 * k + 0.3
        expected = 0.1 if t_arrival - 10.0 <= 0.1 else 0.3
        assert clock.offset_s("s") == pytest.approx(expected - OFFSET_S)
        assert clock.samples("s") == sum(1 for j in range(k + 1) if (0.2 * j + (0.1 if j == 0 else 0.3))
                                         >= t_arrival - 10.0)


def test_a_jump_of_the_source_clock_is_followed_at_once_forward_and_after_the_window_backward() -> None:
    clock = ClockOffset(window_s=10.0, min_latency_s=0.1)
    t = 0.0
    for _ in range(50):  # 10 s on the old offset
        _feed(clock, "s", t, 0.1)
        t += 0.2
    # The source's clock jumps 0.5 s forward: (arrival - capture) drops, the minimum follows at once.
    assert _feed(clock, "s", t, 0.1, offset_s=OFFSET_S + 0.5) == pytest.approx(t)
    t += 0.2
    for _ in range(60):
        _feed(clock, "s", t, 0.1, offset_s=OFFSET_S + 0.5)
        t += 0.2
    # Then 1 s backward: the larger difference waits for the smaller minimum to leave the window.
    last_small_arrival_s = t - 0.2 + 0.1
    stamps = []
    for _ in range(75):  # 15 s
        stamps.append((t, _feed(clock, "s", t, 0.1, offset_s=OFFSET_S - 0.5)))
        t += 0.2
    for t_true, stamp in stamps:
        window_start_s = t_true + 0.1 - 10.0
        if window_start_s < last_small_arrival_s - 1e-6:  # the old minimum is still in the window
            assert stamp == pytest.approx(t_true - 1.0)  # 1 s early: the filter takes it as such
        elif window_start_s > last_small_arrival_s + 1e-6:
            assert stamp == pytest.approx(t_true)  # re-estimated
    assert clock.offset_s("s") == pytest.approx(-(OFFSET_S - 0.5))


@pytest.mark.parametrize(("capture", "arrival"), [(math.nan, 1.0), (1.0, math.inf), (-math.inf, 0.0)])
def test_non_finite_times_are_refused_and_change_nothing(capture: float, arrival: float) -> None:
    clock = ClockOffset(window_s=30.0)
    _feed(clock, "s", 0.0, 0.1)
    with pytest.raises(ValueError, match="non-finite"):
        clock.stamp("s", capture, arrival)
    assert clock.samples("s") == 1 and clock.offset_s("s") == pytest.approx(0.1 - OFFSET_S)


@pytest.mark.parametrize(("window_s", "min_latency_s"), [(0.0, 0.0), (math.inf, 0.0), (1.0, -0.1), (1.0, math.nan)])
def test_bad_settings_are_refused(window_s: float, min_latency_s: float) -> None:
    with pytest.raises(ValueError):
        ClockOffset(window_s, min_latency_s)


def test_the_least_recently_heard_source_is_forgotten_beyond_the_limit() -> None:
    clock = ClockOffset(window_s=30.0)
    for i in range(MAX_SOURCES):
        clock.stamp(f"s{i}", 10.0, 1.0)
    clock.stamp("s0", 10.2, 1.2)  # s0 heard again: s1 is now the oldest
    clock.stamp("new", 10.0, 1.0)
    assert clock.offset_s("s1") is None
    assert clock.offset_s("s0") is not None and clock.offset_s("new") is not None


# ---------------------------------------------------------------------- through the Localizer

def _localizer(source_clock: str) -> Localizer:
    params = LocalizationParams(wheel_radius_m=0.11, track_half_width_m=0.32, prior=Prior(1.0, 1.0, 0.32),
                                source_clock=source_clock, min_latency_s=0.1, clock_window_s=30.0,
                                initial_fixes=1)  # the first fix starts the filter (the stamps are tested)
    loc = Localizer(params, DiffDriveGeometry(0.11, 0.32), (0.0, 0.0, 0.0))
    for k in range(101):  # 1 s parked: history from 0 to 1 s
        loc.on_wheels(0.01 * k, 0.0, 0.0)
    return loc


def test_the_localizer_restamps_an_unsynchronised_source_and_reports_the_offset() -> None:
    loc = _localizer("unsynchronised")
    fix = PoseFix(1.0, 2.0, None, 0.8 + OFFSET_S, 0.01, None, "mocap", t_arrival_s=0.9)
    loc.step(1.0, 0.01, [fix], (0.0, 0.0, 0.0))
    est = loc.estimator
    assert est.initialized and est.last_fix_t_s == pytest.approx(0.8)  # applied at its true capture
    assert loc.status.clock_offset_s == pytest.approx(-OFFSET_S) and loc.status.clock_offset_fixes == 1
    # A fix stamped by the receiver (no arrival time) is on the loop clock already: taken as it is.
    loc.step(1.0, 0.01, [PoseFix(1.0, 2.0, None, 0.95, 0.01, None, "tag")], (0.0, 0.0, 0.0))
    assert est.last_fix_t_s == pytest.approx(0.95) and loc.status.clock_offset_fixes == 1
    nan = PoseFix(1.0, 2.0, None, 0.8, 0.01, None, "mocap", t_arrival_s=math.nan)
    loc.step(1.0, 0.01, [nan], (0.0, 0.0, 0.0))
    assert est.counters["out_of_range"] == 1 and est.counters["failed"] == 0


def test_a_synchronised_localizer_takes_the_stamp_as_it_is() -> None:
    loc = _localizer("synchronised")
    ahead = PoseFix(1.0, 2.0, None, 0.8 + OFFSET_S, 0.01, None, "mocap", t_arrival_s=0.9)
    loc.step(1.0, 0.01, [ahead], (0.0, 0.0, 0.0))
    assert not loc.estimator.initialized and loc.estimator.counters["out_of_range"] == 1  # in the future
    assert loc.status.clock_offset_s is None and loc.status.clock_offset_fixes == 0


# ---------------------------------------------------------------------- ingestion (runtime/fixes.py)

def _params(source_clock: str) -> LocalizationParams:
    return LocalizationParams(wheel_radius_m=0.11, track_half_width_m=0.32, prior=Prior(1.0, 1.0, 0.32),
                              source_clock=source_clock)


def test_an_unsynchronised_stamp_ahead_of_the_wall_clock_is_taken_with_its_arrival_time() -> None:
    fix = fix_from_message(_params("unsynchronised"), lambda: 100.0, lambda: 1.7e9, x_m=1.0, y_m=2.0,
                           t_capture_unix_s=1.7e9 + 1.9, source="mocap")
    assert fix.t_capture_s == pytest.approx(101.9)  # the source's stamp, moved by the host's wall-to-loop offset
    assert fix.t_arrival_s == 100.0  # read on the loop clock at arrival
    stampless = fix_from_message(_params("unsynchronised"), lambda: 100.0, lambda: 1.7e9, x_m=1.0, y_m=2.0)
    assert stampless.t_arrival_s is None  # stamped here: already on the loop clock


def test_a_synchronised_stamp_in_the_future_is_still_refused() -> None:
    with pytest.raises(CommandError, match="future"):
        fix_from_message(_params("synchronised"), lambda: 100.0, lambda: 1.7e9, x_m=1.0, y_m=2.0,
                         t_capture_unix_s=1.7e9 + 1.9)
    fix = fix_from_message(_params("synchronised"), lambda: 100.0, lambda: 1.7e9, x_m=1.0, y_m=2.0,
                           t_capture_unix_s=1.7e9 - 0.2)
    assert fix.t_capture_s == pytest.approx(99.8) and fix.t_arrival_s is None


def test_the_config_keys_reach_the_core_and_a_wrong_value_is_refused() -> None:
    cfg = load(REPO / "config" / "sim.yaml", ["localization.enabled=true", "localization.source_clock=unsynchronised",
                                              "localization.min_latency_s=0.08", "localization.clock_window_s=12"])
    params = localization_params_from(cfg)
    assert params is not None
    assert (params.source_clock, params.min_latency_s, params.clock_window_s) == ("unsynchronised", 0.08, 12.0)
    default = localization_params_from(load(REPO / "config" / "sim.yaml", ["localization.enabled=true"]))
    assert default is not None and (default.source_clock, default.min_latency_s) == ("synchronised", 0.0)
    with pytest.raises(ConfigError):
        load(REPO / "config" / "sim.yaml", ["localization.source_clock=ntp"])
    with pytest.raises(ValueError, match="source_clock"):
        _params("ntp")


def test_status_localization_reports_the_offset_and_its_fixes() -> None:
    loc = _localizer("unsynchronised")
    loc.step(1.0, 0.01, [PoseFix(1.0, 2.0, None, 0.8 + OFFSET_S, 0.01, None, "mocap", t_arrival_s=0.9)],
             (0.0, 0.0, 0.0))
    view = status_dict(loc.status, DiffDriveGeometry(0.11, 0.32), loc.params)
    assert view["clock_offset_s"] == pytest.approx(-OFFSET_S) and view["clock_offset_fixes"] == 1
    plain = _localizer("synchronised")
    view = status_dict(plain.status, DiffDriveGeometry(0.11, 0.32), plain.params)
    assert view["clock_offset_s"] is None and view["clock_offset_fixes"] == 0
