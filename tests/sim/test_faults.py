"""Every injected fault, switched at run time on a lock-step SimRobot, seen with raw frames."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import pytest

from sim_bus.faults import FaultInjector, FaultParams
from sim_bus.robot import SimParams
from tests.sim.conftest import (
    CLEAR_ERRORS,
    ENCODER,
    HEARTBEAT,
    IDLE,
    closed_loop,
    estimates_of,
    frame,
    heartbeat_of,
    input_vel,
)

NO_WATCHDOG = SimParams(watchdog_timeout_s=0.0)


def run_for(rig: Any, start_s: float, end_s: float, step_s: float = 0.01) -> list[Any]:
    got: list[Any] = []
    n = round((end_s - start_s) / step_s)
    for k in range(1, n + 1):
        got += rig.step_to(start_s + k * step_s)
    return got


def test_drop_fraction_one_loses_every_frame_both_ways(make_rig: Any) -> None:
    rig = make_rig(replace(NO_WATCHDOG, faults=FaultParams(drop_fraction=1.0)))
    rig.step_to(0.0)
    rig.host.send(closed_loop(0))
    assert run_for(rig, 0.0, 0.5) == []
    assert not rig.robot.axes["right"].armed  # the command was lost on the way in
    assert rig.robot.counters()["rx_dropped"] == 1


def test_drop_fraction_loses_about_that_share_of_frames(make_rig: Any) -> None:
    rig = make_rig(replace(NO_WATCHDOG, faults=FaultParams(drop_fraction=0.25, seed=3)))
    got = rig.step_to(0.0) + run_for(rig, 0.0, 1.0)
    c = rig.robot.counters()
    # Due in [0, 1] s: 2 axes * (101 estimates + 11 heartbeats) = 224 frames.
    assert c["tx_frames"] + c["tx_dropped"] == 224 and len(got) == c["tx_frames"]
    # Expected loss 0.25 * 224 = 56; binomial sd ≈ sqrt(224 * 0.25 * 0.75) ≈ 6.5; allow ±4 sd.
    assert 30 <= c["tx_dropped"] <= 82


def test_drop_fraction_switched_to_zero_at_run_time_restores_every_frame(make_rig: Any) -> None:
    rig = make_rig(replace(NO_WATCHDOG, faults=FaultParams(drop_fraction=1.0)))
    assert run_for(rig, 0.0, 0.1) == []
    rig.robot.faults.drop_fraction = 0.0
    got = run_for(rig, 0.1, 0.2)
    # 10 estimates per axis in (0.1, 0.2] plus one heartbeat per axis at 0.2.
    assert len(got) == 2 * (10 + 1)


def test_delay_holds_device_frames_back_and_keeps_their_sampled_content(make_rig: Any) -> None:
    rig = make_rig(replace(NO_WATCHDOG, faults=FaultParams(delay_s=0.05)))
    rig.host.send(closed_loop(0), input_vel(0, 2.0))
    got = rig.step_to(0.0)
    assert got == []  # the t = 0 frames are due at 0.05
    got = rig.step_to(0.1)
    estimates = [estimates_of(m)[0] for m in rig.host.of(0, ENCODER, got)]
    # Sampled at 0, 0.01, ..., 0.05 (released by 0.10): pos = 2 rev/s * t.
    assert estimates == pytest.approx([0.0, 0.02, 0.04, 0.06, 0.08, 0.10], abs=1e-6)
    assert rig.robot.counters()["tx_delayed"] > 0


def test_silenced_wheel_sends_nothing_but_still_obeys(make_rig: Any) -> None:
    rig = make_rig(replace(NO_WATCHDOG, faults=FaultParams(silence=frozenset({"left"}))))
    rig.step_to(0.0)
    rig.host.send(closed_loop(1), input_vel(1, -1.0))
    got = run_for(rig, 0.0, 0.5)
    assert rig.host.of(1, ENCODER, got) == [] and rig.host.of(1, HEARTBEAT, got) == []
    assert len(rig.host.of(0, ENCODER, got)) == 50  # the right axis is unaffected
    # -1 motor rev/s * 2π * (-1) / 1 = 2π wheel rad/s for 0.5 s → π rad.
    assert rig.robot.plant.left.angle_rad == pytest.approx(math.pi)
    rig.robot.faults.silence = frozenset()
    got = run_for(rig, 0.5, 0.6)
    assert len(rig.host.of(1, ENCODER, got)) == 10


def test_error_fault_idles_the_axis_reports_it_and_latches_until_cleared(make_rig: Any) -> None:
    rig = make_rig(NO_WATCHDOG)
    rig.step_to(0.0)
    rig.host.send(closed_loop(0), input_vel(0, 1.0))
    rig.step_to(0.1)
    assert rig.robot.axes["right"].armed
    rig.robot.faults.error = frozenset({"right"})
    got = run_for(rig, 0.1, 0.2)
    hb = rig.host.of(0, HEARTBEAT, got)[-1]
    assert heartbeat_of(hb) == (0x40, IDLE) and hb.data[5] == 1  # MOTOR_FAILED, motor-error flag
    assert estimates_of(rig.host.of(0, ENCODER, got)[-1])[1] == 0.0  # stopped (no lag)
    rig.host.send(closed_loop(0))  # refused while the error is there
    rig.robot.faults.error = frozenset()
    got = run_for(rig, 0.2, 0.3)
    assert heartbeat_of(rig.host.of(0, HEARTBEAT, got)[-1]) == (0x40, IDLE)  # latched
    rig.host.send(frame(0, CLEAR_ERRORS), closed_loop(0))
    got = run_for(rig, 0.3, 0.4)
    assert heartbeat_of(rig.host.of(0, HEARTBEAT, got)[-1]) == (0, 8)


def test_bus_stopped_stops_everything_in_and_out_and_the_watchdog_bites(make_rig: Any) -> None:
    rig = make_rig(SimParams(watchdog_timeout_s=0.1))
    rig.step_to(0.0)
    rig.host.send(closed_loop(0))
    rig.step_to(0.01)
    rig.robot.faults.bus_stopped = True
    got: list[Any] = []
    for k in range(2, 31):  # keep commanding through the outage
        rig.host.send(input_vel(0, 1.0))
        got += rig.step_to(k * 0.01)
    assert got == []
    assert rig.robot.counters()["rx_stopped"] == 29
    rig.robot.faults.bus_stopped = False
    got = run_for(rig, 0.30, 0.40)
    # No frame fed it after t = 0 (the outage ate them all): tripped at 0.1.
    assert heartbeat_of(rig.host.of(0, HEARTBEAT, got)[-1]) == (0x800, IDLE)


def test_corrupt_length_sends_device_frames_one_byte_short(make_rig: Any) -> None:
    rig = make_rig(replace(NO_WATCHDOG, faults=FaultParams(corrupt_fraction=1.0, corrupt_mode="length")))
    got = run_for(rig, 0.0, 0.2)
    assert got and all(len(m.data) == 7 for m in got)  # DLC 7 instead of the DBC's 8


def test_corrupt_nan_puts_nan_in_encoder_estimates_only(make_rig: Any) -> None:
    rig = make_rig(replace(NO_WATCHDOG, faults=FaultParams(corrupt_fraction=1.0, corrupt_mode="nan")))
    got = run_for(rig, 0.0, 0.2)
    enc = rig.host.of(0, ENCODER, got)
    assert enc and all(math.isnan(v) for m in enc for v in estimates_of(m))
    assert all(len(m.data) == 8 and heartbeat_of(m) == (0, IDLE) for m in rig.host.of(0, HEARTBEAT, got))


def test_corrupt_fraction_half_breaks_about_half_and_the_rest_are_sound(make_rig: Any) -> None:
    rig = make_rig(replace(NO_WATCHDOG, faults=FaultParams(corrupt_fraction=0.5, corrupt_mode="nan", seed=1)))
    got = run_for(rig, 0.0, 1.0)
    enc = rig.host.of(0, ENCODER, got) + rig.host.of(1, ENCODER, got)
    broken = sum(1 for m in enc if math.isnan(estimates_of(m)[0]))
    # 2 axes * 101 estimates (t = 0 .. 1 s) = 202, p = 0.5: expected 101, sd ≈ 7; allow ±4 sd.
    assert len(enc) == 202 and 73 <= broken <= 129


def test_injector_parses_text_values_as_the_hub_sends_them() -> None:
    f = FaultInjector()
    f.set("drop_fraction", "0.2")
    f.set("silence", "right,left")
    f.set("error", "[left]")
    f.set("bus_stopped", "true")
    f.set("corrupt_mode", "length")
    f.set("delay_s", "0.05")
    assert f.snapshot() == {
        "drop_fraction": 0.2,
        "delay_s": 0.05,
        "silence": ["left", "right"],
        "deaf": [],
        "error": ["left"],
        "bus_stopped": True,
        "corrupt_fraction": 0.0,
        "corrupt_mode": "length",
    }
    f.set("silence", "none")
    assert f.silence == frozenset()


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("drop_fraction", "1.5"),
        ("drop_fraction", "nan"),
        ("delay_s", "-1"),
        ("silence", "front"),
        ("bus_stopped", "maybe"),
        ("corrupt_mode", "bits"),
        ("no_such_fault", "1"),
    ],
)
def test_injector_rejects_bad_values_and_changes_nothing(name: str, value: str) -> None:
    f = FaultInjector()
    before = f.snapshot()
    with pytest.raises(ValueError):
        f.set(name, value)
    assert f.snapshot() == before


def test_params_and_injector_take_the_config_fault_names() -> None:
    from typing import get_type_hints

    names = set(FaultInjector().snapshot())
    assert names == {n for n in get_type_hints(FaultParams) if n != "seed"}
    # The config's sim.faults keys (wmr_drive/config/__init__.py FaultsConfig) are the same names, but for
    # slip_events: a schedule in simulated time for the plant (sim_bus/ground.py), not a frame fault.
    config = pytest.importorskip("wmr_drive.config")
    assert names == set(config.FaultsConfig.__struct_fields__) - {"slip_events"}



@pytest.mark.parametrize(("name", "value"), [
    ("drop_fraction", 0.1), ("delay_s", 0.02), ("silence", frozenset({"right"})), ("deaf", frozenset({"left"})),
    ("error", frozenset({"right"})), ("bus_stopped", True), ("corrupt_fraction", 0.5),
])
def test_quiet_says_whether_any_fault_is_in_force(name: str, value: Any) -> None:
    # The devices skip every fault check while `quiet`: each fault must clear it, and clearing it restores it.
    faults = FaultInjector()
    assert faults.quiet
    faults.set(name, value)
    assert not faults.quiet
    faults.clear()
    assert faults.quiet
    assert not FaultInjector(FaultParams(**{name: value})).quiet  # also when the config sets it


def test_a_pending_reboot_is_not_quiet_until_it_is_taken() -> None:
    faults = FaultInjector()
    faults.corrupt_mode = "length"  # a mode alone injects nothing
    assert faults.quiet
    faults.request_reboot("left")
    assert not faults.quiet
    assert faults.take_reboots() == frozenset({"left"})
    assert faults.quiet


def test_a_fault_switched_on_between_steps_of_a_quiet_run_takes_effect_at_once(make_rig: Any) -> None:
    rig = make_rig(NO_WATCHDOG)
    rig.step_to(0.0)
    assert run_for(rig, 0.0, 0.1)  # frames flow while quiet
    rig.robot.faults.silence = "right"
    rig.robot.faults.bus_stopped = True
    assert run_for(rig, 0.1, 0.3) == []
    rig.robot.faults.clear()
    assert run_for(rig, 0.3, 0.4)
