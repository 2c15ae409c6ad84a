"""Edge cases of the safety path, found in review: commands racing arming, stalls, cancelled replies."""

from __future__ import annotations

import math
from concurrent.futures import Future
from pathlib import Path
from typing import Any

import pytest

from wmr_drive.cli.app import simulate
from wmr_drive.config import Config, load
from wmr_drive.core.state_machine import EStop, Reset, SetPose, Stop
from wmr_drive.runtime.api import CommandError
from wmr_drive.runtime.commands import CoreCommands
from wmr_drive.runtime.trajectory_specs import TrajectoryError, parse_trajectory
from wmr_drive.telemetry.schema import RejectedCommand, decode_trajectory

REPO = Path(__file__).resolve().parents[2]
DIAGONAL = {"kind": "line", "start": [0, 0], "end": [10, 10], "speed": 0.1}
IDEAL = ["sim.motor_time_constant_s=0", "sim.encoder_counts_per_rev=0"]


def config(*overrides: str) -> Config:
    return load(REPO / "config" / "sim.yaml", [*IDEAL, *overrides])


def states_of(log: list[tuple[float, str, Any]]) -> dict[float, str]:
    return {round(t, 2): state for t, state, _ in log}


def test_an_estop_while_re_arming_holds_estop_and_fails_the_pending_reset() -> None:
    log: list[tuple[float, str, Any]] = []
    futures: dict[str, Future[dict[str, Any]]] = {}

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        k = round(t_s * 100)
        log.append((t_s, core.state, core.fault))
        if k == 100:
            futures["estop1"] = core.submit(EStop())
        if k == 150:
            futures["reset"] = core.submit(Reset())  # arming takes up to one heartbeat period (0.1 s)
        if k == 151:
            futures["estop2"] = core.submit(EStop())  # while that reset is still arming

    summary = simulate(config(), DIAGONAL, 5.0, on_cycle=on_cycle)
    with pytest.raises(CommandError, match="e-stop requested"):
        futures["reset"].result(timeout=0)
    states = states_of(log)
    assert all(states[round(t / 100, 2)] == "ESTOP" for t in range(152, 501))  # never re-armed, never FAULT
    assert summary["state"] == "ESTOP"
    assert summary["startup_failure"] is None


def test_an_estop_during_start_up_waits_for_reset_instead_of_failing_or_arming() -> None:
    log: list[tuple[float, str, Any]] = []

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        log.append((t_s, core.state, core.fault))
        if round(t_s * 100) == 1:
            core.submit(EStop())

    summary = simulate(config(), DIAGONAL, 4.0, on_cycle=on_cycle)
    assert summary["state"] == "ESTOP" and summary["startup_failure"] is None
    assert {s for t, s, _ in log if t > 0.05} == {"ESTOP"}


def test_stop_during_start_up_cancels_the_queued_trajectory() -> None:
    replies: list[Future[dict[str, Any]]] = []

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        if round(t_s * 100) == 1:
            replies.append(core.submit(Stop()))

    summary = simulate(config(), DIAGONAL, 3.0, on_cycle=on_cycle)
    assert replies[0].result(timeout=0)["ok"] is True
    assert summary["state"] == "IDLE"
    assert math.hypot(summary["true_x_m"], summary["true_y_m"]) < 1e-6  # never moved


def test_a_control_loop_stall_longer_than_the_limit_is_a_fault() -> None:
    # Lock-step cycles are 10 ms apart; an on_cycle hook cannot stretch time, so drive the core
    # directly: one cycle 0.3 s after the previous one.
    from wmr_drive.backends import backend_for
    from wmr_drive.cli.app import Daemon, LockstepClock

    cfg = config()
    clock = LockstepClock()
    with backend_for(cfg).lockstep_sim() as sim:
        robot = sim.robot
        daemon = Daemon(cfg, sim_link=sim.link, clock=clock)
        try:
            core = daemon.core
            t = 0.0
            for _ in range(100):
                clock.t_s = t
                robot.advance_to(t)
                core.cycle(t)
                t = round(t + 0.01, 6)
            assert core.state == "IDLE"
            t = round(t + 0.3, 6)
            clock.t_s = t
            robot.advance_to(t)  # the drives kept sending: their frames look fresh
            core.cycle(t)
            assert core.state == "FAULT"
            assert core.fault is not None and "control loop stalled for 0.310 s" in core.fault
            assert core.latest_sample().right_cmd_rad_s == 0.0  # type: ignore[union-attr]
        finally:
            daemon.close()


def test_a_cancelled_command_is_neither_applied_nor_fatal_to_the_loop() -> None:
    seen: dict[str, Any] = {}

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        k = round(t_s * 100)
        if k == 100:
            fut = core.submit(SetPose(100.0, 0.0, 0.0))
            assert fut.cancel()  # the caller gave up before the loop took it
            seen["cancelled"] = fut
        if k == 110:
            seen["x_m"] = core.odometry.x_m

    summary = simulate(config("sim.start_pose=[0, 0, 0]"), {"kind": "hold", "pose": [0, 0, 0]}, 1.5,
                       on_cycle=on_cycle)
    assert seen["x_m"] == pytest.approx(0.0, abs=1e-6)
    assert summary["state"] == "TRACKING"  # the loop kept running


def test_a_command_that_times_out_is_withdrawn_and_never_applied_later() -> None:
    from wmr_drive.backends import backend_for
    from wmr_drive.cli.app import Daemon, LockstepClock

    cfg = config()
    clock = LockstepClock()
    with backend_for(cfg).lockstep_sim() as sim:
        robot = sim.robot
        daemon = Daemon(cfg, sim_link=sim.link, clock=clock)
        try:
            core = daemon.core
            for k in range(50):
                clock.t_s = k * 0.01
                robot.advance_to(clock.t_s)
                core.cycle(clock.t_s)
            commands = CoreCommands(core, reply_timeout_s=0.05)  # nobody cycles while we wait
            with pytest.raises(CommandError, match="not applied"):
                commands.set_pose(100.0, 0.0, 0.0)
            for k in range(50, 60):
                clock.t_s = k * 0.01
                robot.advance_to(clock.t_s)
                core.cycle(clock.t_s)
            assert core.odometry.x_m == pytest.approx(0.0, abs=1e-6)
        finally:
            daemon.close()


def test_setting_the_pose_while_tracking_is_refused() -> None:
    replies: list[Future[dict[str, Any]]] = []

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        if round(t_s * 100) == 200:
            replies.append(core.submit(SetPose(0.0, 1.0, 0.0)))

    summary = simulate(config(), DIAGONAL, 3.0, on_cycle=on_cycle)
    with pytest.raises(CommandError, match="not while TRACKING"):
        replies[0].result(timeout=0)
    assert summary["fault"] is None


def test_odometry_does_not_integrate_one_wheel_while_the_other_is_silent() -> None:
    seen: dict[str, float] = {}

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        k = round(t_s * 100)
        if k == 300:
            robot.faults.set("silence", ["right"])
        if k == 302:  # still armed for a few cycles (50 ms timeout): the left wheel keeps moving
            seen["theta_before"] = core.odometry.theta_rad
        if k == 304:
            seen["theta_after"] = core.odometry.theta_rad

    simulate(config(), DIAGONAL, 3.2, on_cycle=on_cycle)
    # Integrating the left wheel alone would turn the estimate by v dt / (2 l_a) per cycle.
    assert seen["theta_after"] == pytest.approx(seen["theta_before"], abs=1e-9)


@pytest.mark.parametrize(
    ("spec", "field"),
    [
        ({"kind": "hold", "pose": [1e300, 0, 0]}, "pose[0]"),
        ({"kind": "circle", "centre": [1e300, 0], "speed": 0.1}, "centre[0]"),
        ({"kind": "line", "start": [-1e308, 0], "end": [1e308, 0], "speed": 0.1}, "end[0]"),
        ({"kind": "circle", "radius": 1e308, "speed": 0.1}, "radius"),
        ({"kind": "circle", "radius": 1.0, "speed": 0.1, "turns": 1e308}, "turns"),
        ({"kind": "circle", "radius": 0.01, "speed": 1.0}, "radius"),  # 100 rad/s > 6 rad/s
    ],
)
def test_absurd_trajectory_geometry_is_rejected_naming_the_field(spec: dict[str, Any], field: str) -> None:
    with pytest.raises(TrajectoryError) as info:
        parse_trajectory(spec, max_speed_m_s=1.5, max_angular_speed_rad_s=6.0)
    assert str(info.value).startswith(f"{field}:"), str(info.value)


def test_absurdly_deep_json_is_rejected_not_an_internal_error() -> None:
    payload = b'{"kind": "hold", "x": ' + b"[" * 200_000 + b"]" * 200_000 + b"}"
    with pytest.raises(RejectedCommand, match=r"nested too deeply|nesting deeper"):
        decode_trajectory(payload)
