"""Regression tests from the review of the ported stop (issue 16 on the pure state machine).

A stop decelerates along the path only while the robot is on it; a robot held back is stopped from
its measured speed (a stop must never drive a robot towards a reference that has run ahead). A
reset whose bring-up fails half-way leaves no drive enabled. The `stopping` flag never outlives
TRACKING. Every stop reply says how long it takes. A rejected circle changes nothing.
"""

from __future__ import annotations

from drivers.base import WheelFeedback
from tests.unit.test_state_machine import STOP_CALLS, Rig, rejected, reply
from tests.unit.test_state_machine_loop import Loop
from wmr_drive.core.state_machine import Accepted, CmdVel, EStop, Reset, StartTrajectory, State, Stop
from wmr_drive.runtime.api import CommandError
from wmr_drive.runtime.trajectory_specs import parse_trajectory

FAST = {"kind": "line", "start": [0, 0], "end": [5, 0], "speed": 1.0}


def _blocked_then_stopped(rig: Rig) -> Accepted:
    """2.5 s with both wheels blocked at 0 (the reference runs ~2 m ahead at 1 m/s), then Stop."""
    rig.arm()
    rig.step(StartTrajectory(parse_trajectory(FAST)))
    for _ in range(250):
        rig.step(fb_r=WheelFeedback(0.0, 0.0, rig.t_s + 0.01), fb_l=WheelFeedback(0.0, 0.0, rig.t_s + 0.01))
    rig.angles_rad, rig.speeds_rad_s = [0.0, 0.0], [0.0, 0.0]
    out = rig.step(Stop(), fb_r=WheelFeedback(0.0, 0.0, rig.t_s + 0.01), fb_l=WheelFeedback(0.0, 0.0, rig.t_s + 0.01))
    stop = reply(out, rig.tickets[0])
    assert isinstance(stop, Accepted)
    return stop


def test_a_stop_of_a_blocked_robot_commands_zero_at_once_instead_of_chasing_its_reference() -> None:
    rig = Rig()
    stop = _blocked_then_stopped(rig)
    # Measured speed 0 at the stop: nothing to decelerate (before the fix: stop_s 2 s at the 1.5 m/s cap).
    assert stop.data == {"ok": True, "state": "IDLE", "stop_s": 0.0}
    out = rig.step(fb_r=WheelFeedback(0.0, 0.0, rig.t_s + 0.01), fb_l=WheelFeedback(0.0, 0.0, rig.t_s + 0.01))
    assert out.wheel_speeds_rad_s is not None and max(abs(w) for w in out.wheel_speeds_rad_s) < 1e-9


def test_a_stopped_robot_released_after_its_stop_does_not_lurch_forward() -> None:
    rig = Rig()
    _blocked_then_stopped(rig)
    x0 = rig.machine.pose[0]
    for _ in range(400):  # the obstacle gives way: the wheels follow the commands again
        rig.step()
    assert rig.state() == State.IDLE
    assert abs(rig.machine.pose[0] - x0) < 1e-6  # it was told to stop: it stays (was > 2 m)


def test_a_stop_on_the_path_still_decelerates_along_it() -> None:
    rig = Rig()
    rig.arm()
    rig.step(StartTrajectory(parse_trajectory(FAST)))
    for _ in range(300):
        rig.step()
    stop = reply(rig.step(Stop()), rig.tickets[0])
    assert isinstance(stop, Accepted) and stop.data["stopping"] and stop.data["state"] == "TRACKING"
    assert 1.9 <= stop.data["stop_s"] <= 2.0 + 1e-9  # from 1 m/s at 0.5 m/s²
    assert rig.machine.trajectory is not None and rig.machine.trajectory.kind == "line"  # the same path


def test_a_reset_whose_second_bring_up_raises_leaves_no_drive_enabled() -> None:
    loop = Loop()
    loop.arm()
    loop.core.submit(EStop())
    loop.cycle()
    loop.left.raises = {"request_enable": OSError("bus off")}
    fut = loop.core.submit(Reset())
    start = len(loop.calls)
    loop.cycle()
    try:
        fut.result(timeout=0)
        raise AssertionError("the reset must fail")
    except CommandError:
        pass
    calls = loop.calls[start:]
    enabled = next(i for i, (who, m, _) in enumerate(calls) if who == "right" and m == "request_enable")
    assert any(who == "right" and m == "disable" for who, m, _ in calls[enabled:])  # disabled again
    assert loop.core.state == State.ESTOP


def test_the_stopping_flag_never_outlives_tracking() -> None:
    rig = Rig()
    rig.arm()
    rig.step(StartTrajectory(parse_trajectory(FAST)))
    for _ in range(50):
        rig.step()
    rig.step(Stop())
    assert rig.machine.stopping
    out = rig.step(EStop())
    assert out.calls == STOP_CALLS and rig.state() == State.ESTOP and not rig.machine.stopping
    rig.step(Reset())
    rig.step()
    assert rig.state() == State.IDLE and not rig.machine.stopping
    rig.step(StartTrajectory(parse_trajectory(FAST)))
    for _ in range(50):
        rig.step()
    rig.step(Stop())
    rig.step(CmdVel(0.1, 0.0, rig.t_s))
    assert rig.state() == State.TELEOP and not rig.machine.stopping


def test_every_stop_reply_says_how_long_it_takes() -> None:
    rig = Rig()
    rig.arm()
    out = rig.step(Stop())
    assert reply(out, rig.tickets[0]) == Accepted({"ok": True, "state": "IDLE", "stop_s": 0.0})
    for _ in range(30):
        rig.step(CmdVel(0.3, 0.0, rig.t_s))
    stop = reply(rig.step(Stop()), rig.tickets[0])
    assert isinstance(stop, Accepted) and stop.data["stopping"] and stop.data["stop_s"] > 0.0


def test_a_rejected_circle_leaves_the_running_literal_compensator_as_it_was() -> None:
    rig = Rig(controller="proposed", feedforward=None, compensator="literal")
    rig.arm()
    rig.step(StartTrajectory(parse_trajectory({"kind": "circle", "radius": 1.0, "speed": 0.2})))
    for _ in range(100):
        rig.step()
    ctrl = rig.machine.controller
    before = (ctrl._right_scale, ctrl._left_scale)  # type: ignore[attr-defined]
    assert before != (1.0, 1.0)
    out = rig.step(StartTrajectory(parse_trajectory({"kind": "circle", "radius": 0.2, "speed": 0.1})))
    assert "must exceed track_half_width_m" in rejected(out, rig.tickets[0])
    assert rig.machine.trajectory is not None and rig.machine.trajectory.kind == "circle"
    assert (ctrl._right_scale, ctrl._left_scale) == before  # type: ignore[attr-defined]
