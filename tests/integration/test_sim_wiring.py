"""A simulated robot built wrong (`sim.wiring`) moves as a miswired real one does, on every drive family.

Each test arms both drives through the real driver stack in lock-step, commands one drive (or
both) and compares the ground-truth wheel turns with what the drives' own feedback says. The
daemon believes `drives`; `sim.wiring` is the truth: a swapped pair turns the other wheel, a
reversed motor turns its wheel backward, an 8 % heavier gear turns it 8 % less per motor turn.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from wmr_drive.backends import backend_for
from wmr_drive.config import load

REPO = Path(__file__).resolve().parents[2]
PERIOD_S = 0.01
SPEED_RAD_S = 2.0  # wheel speed commanded [rad/s]
RUN_S = 1.0  # commanded this long once both drives are armed [s] ...
SETTLE_S = 0.5  # ... then zero this long: turns are compared at rest, where feedback lag does not count

# (config, overrides, the wiring key of the pair: (key, right drive's value, left drive's value))
FAMILIES = {
    "odrive-0.5": ("sim.yaml", [], ("node_id", 0, 1)),
    "odrive-0.6": ("sim.yaml", ["sim.odrive_firmware='0.6'"], ("node_id", 0, 1)),
    "cia402": ("sim-cia402.yaml", [], ("node_id", 1, 2)),
    "roboclaw": ("sim-roboclaw.yaml", [], ("channel", "M1", "M2")),
}


@dataclass
class Turns:
    """Wheel turns over the commanded interval [rad]: ground truth and the drives' own feedback."""

    true_right: float
    true_left: float
    fed_right: float
    fed_left: float
    fed_right_speeds: list[float]  # the right drive's feedback speed each cycle from the first command [rad/s]


def _drive(config: str, overrides: list[str], right_rad_s: float, left_rad_s: float) -> Turns:
    cfg = load(REPO / "config" / config, overrides)
    backend = backend_for(cfg)
    now = [0.0]
    with backend.lockstep_sim() as sim:
        robot = sim.robot
        hw = backend.build_hardware(sim_link=sim.link, clock=lambda: now[0])
        drives = (hw.right, hw.left)
        plant = robot.plant  # type: ignore[attr-defined]
        start: tuple[float, float, float, float] | None = None
        speeds: list[float] = []
        try:
            for k in range(int(6.0 / PERIOD_S)):
                t = now[0] = k * PERIOD_S
                robot.advance_to(t)
                for port in hw.ports:
                    port.poll(t)
                if k == 0:
                    for d in drives:
                        d.request_enable(t)
                armed = all(d.status().armed for d in drives)
                if armed and start is None:
                    fb = [d.feedback() for d in drives]
                    assert fb[0] is not None and fb[1] is not None
                    start = (plant.right.angle_rad, plant.left.angle_rad, fb[0].angle_rad, fb[1].angle_rad)
                    t_start = t
                if start is not None:
                    fb_right = hw.right.feedback()
                    speeds.append(math.nan if fb_right is None else fb_right.speed_rad_s)
                if start is not None and t >= t_start + RUN_S + SETTLE_S:
                    break
                # zero until both are armed (feeds the drives' watchdogs, as the daemon does) and after the run
                moving = start is not None and t < t_start + RUN_S
                hw.right.set_wheel_speed(right_rad_s if moving else 0.0, t)
                hw.left.set_wheel_speed(left_rad_s if moving else 0.0, t)
                for port in hw.ports:
                    port.end_cycle(t)
            assert start is not None, f"drives never armed: {[d.status() for d in drives]}"
            fb = [d.feedback() for d in drives]
            assert fb[0] is not None and fb[1] is not None
            return Turns(plant.right.angle_rad - start[0], plant.left.angle_rad - start[1],
                         fb[0].angle_rad - start[2], fb[1].angle_rad - start[3], speeds)
        finally:
            for d in drives:
                d.disable(now[0])
            hw.close()


def _wiring(family: str, right: dict[str, object], left: dict[str, object]) -> tuple[str, list[str]]:
    config, overrides, _ = FAMILIES[family]
    out = list(overrides)
    for wheel, fields in (("right", right), ("left", left)):
        out += [f"sim.wiring.{wheel}.{k}={v}" for k, v in fields.items()]
    return config, out


def _swap(family: str) -> tuple[dict[str, object], dict[str, object]]:
    key, right_id, left_id = FAMILIES[family][2]
    return {key: left_id}, {key: right_id}


EXPECTED_TURNS_RAD = SPEED_RAD_S * RUN_S


@pytest.mark.parametrize("family", list(FAMILIES))
def test_as_configured_each_drive_turns_its_own_wheel_forward(family: str) -> None:
    config, overrides = _wiring(family, {}, {})
    turns = _drive(config, overrides, SPEED_RAD_S, 0.0)
    assert turns.true_right == pytest.approx(EXPECTED_TURNS_RAD, rel=0.1)
    assert abs(turns.true_left) < 0.01
    assert turns.fed_right == pytest.approx(turns.true_right, rel=0.02)


@pytest.mark.parametrize("family", list(FAMILIES))
def test_a_swapped_pair_commanding_the_right_drive_forward_turns_the_left_wheel_backward(family: str) -> None:
    right, left = _swap(family)
    config, overrides = _wiring(family, right, left)
    turns = _drive(config, overrides, SPEED_RAD_S, 0.0)
    # drives.right's motor sits on the left wheel, mounted mirrored (drives.left.direction -1)
    assert abs(turns.true_right) < 0.01
    assert turns.true_left == pytest.approx(-EXPECTED_TURNS_RAD, rel=0.1)
    # ... while its own encoder tells the daemon the right wheel went forward, as a real one would
    assert turns.fed_right == pytest.approx(EXPECTED_TURNS_RAD, rel=0.1)
    assert abs(turns.fed_left) < 0.01


@pytest.mark.parametrize("family", list(FAMILIES))
def test_a_reversed_right_motor_turns_the_right_wheel_backward_while_its_encoder_says_forward(family: str) -> None:
    config, overrides = _wiring(family, {"direction": -1}, {})
    turns = _drive(config, overrides, SPEED_RAD_S, SPEED_RAD_S)
    assert turns.true_right == pytest.approx(-EXPECTED_TURNS_RAD, rel=0.1)
    assert turns.true_left == pytest.approx(EXPECTED_TURNS_RAD, rel=0.1)
    assert turns.fed_right == pytest.approx(EXPECTED_TURNS_RAD, rel=0.1)


@pytest.mark.parametrize("family", list(FAMILIES))
def test_an_8_percent_heavier_left_gear_turns_the_left_wheel_8_percent_less_than_odometry_believes(
        family: str) -> None:
    config, overrides = _wiring(family, {}, {"gear_ratio": 1.08})
    turns = _drive(config, overrides, SPEED_RAD_S, SPEED_RAD_S)
    assert turns.true_left / turns.true_right == pytest.approx(1 / 1.08, rel=2e-3)
    # the drive's speed loop holds the motor speed the daemon asked for; the wheel turns 1/1.08 of it
    assert turns.true_left / turns.fed_left == pytest.approx(1 / 1.08, rel=2e-3)
    assert turns.true_right / turns.fed_right == pytest.approx(1.0, rel=2e-3)


@pytest.mark.parametrize("family", list(FAMILIES))
def test_swapped_reversed_and_geared_at_once(family: str) -> None:
    right, left = _swap(family)
    config, overrides = _wiring(family, {**right, "direction": -1}, {**left, "gear_ratio": 1.08})
    only_left_drive = _drive(config, overrides, 0.0, SPEED_RAD_S)
    # drives.left (believed mirrored) turns the right wheel, whose motor is truly mirrored too: forward
    assert only_left_drive.true_right == pytest.approx(EXPECTED_TURNS_RAD, rel=0.1)
    assert abs(only_left_drive.true_left) < 0.01
    only_right_drive = _drive(config, overrides, SPEED_RAD_S, 0.0)
    # drives.right turns the left wheel backward, through the 8 % heavier gear
    assert only_right_drive.true_left == pytest.approx(-only_right_drive.fed_right / 1.08, rel=2e-3)
    assert math.isclose(only_right_drive.true_right, 0.0, abs_tol=0.01)


@pytest.mark.parametrize("family", list(FAMILIES))
def test_the_dead_time_delays_the_wheels_response_by_exactly_its_length(family: str) -> None:
    config, overrides = _wiring(family, {}, {})

    def first_moving_cycle(*extra: str) -> int:
        speeds = _drive(config, [*overrides, *extra], SPEED_RAD_S, 0.0).fed_right_speeds
        return next(k for k, w in enumerate(speeds) if w > 0.05 * SPEED_RAD_S)

    undelayed = first_moving_cycle()
    assert first_moving_cycle("sim.motor_delay_s=0.05") == undelayed + 5
    assert first_moving_cycle("sim.right_motor_delay_s=0.03", "sim.left_motor_delay_s=0.2") == undelayed + 3


def test_over_the_socketcand_hub_a_swapped_pair_turns_the_other_wheel_backward() -> None:
    """`wmr-drive sim`'s hub serves the same truth: the drives reached over socketcand in real time."""
    from sim_bus.runner import SimServer

    overrides = ["sim.wiring.right.node_id=1", "sim.wiring.left.node_id=0"]
    sim_cfg = load(REPO / "config" / "sim-hub.yaml", overrides)
    with SimServer(backend_for(sim_cfg).sim_params(), "127.0.0.1", 0) as server:  # type: ignore[attr-defined]
        cfg = load(REPO / "config" / "sim-hub.yaml", [*overrides, f"bus.port={server.port}"])
        backend = backend_for(cfg)
        hw = backend.build_hardware()
        drives = (hw.right, hw.left)
        start: tuple[float, float] | None = None
        t0 = time.monotonic()
        for d in drives:
            d.request_enable(t0)
        try:
            while (t := time.monotonic()) < t0 + 10.0:
                for port in hw.ports:
                    port.poll(t)
                if start is None and all(d.status().armed for d in drives):
                    truth = server.robot.wheel_states  # (angle_rad, speed_rad_s) per wheel, under the robot's lock
                    start, t_start = (truth["right"][0], truth["left"][0]), t
                if start is not None and t > t_start + RUN_S + SETTLE_S:
                    break
                moving = start is not None and t < t_start + RUN_S
                hw.right.set_wheel_speed(SPEED_RAD_S if moving else 0.0, t)
                hw.left.set_wheel_speed(0.0, t)
                for port in hw.ports:
                    port.end_cycle(t)
                time.sleep(PERIOD_S)
            assert start is not None, f"drives never armed: {[d.status() for d in drives]}"
            truth = server.robot.wheel_states
            true_right, true_left = truth["right"][0] - start[0], truth["left"][0] - start[1]
        finally:
            for d in drives:
                d.disable(time.monotonic())
            hw.close()
    assert abs(true_right) < 0.01
    assert true_left == pytest.approx(-EXPECTED_TURNS_RAD, rel=0.3)  # real time: the run lasts about RUN_S
