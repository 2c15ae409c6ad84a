"""The state machine's link supervision (core/link_watch.py) and reboot handling, on fake drives
and a fake port whose link state the test scripts: a link that is not connected faults in that
step naming it; its return re-synchronises the drives (zero and disable again, then both must
report) before a reset may re-arm; bus-offs latch; a reboot faults and re-seeds the odometry;
an impossible wheel angle step never moves the pose."""

from __future__ import annotations

import dataclasses

import pytest

from drivers.base import LinkStatus
from drivers.common import STATUS_BEFORE_CONTACT
from tests.fakes import calls_of
from tests.unit.test_state_machine_loop import STOP_SEQUENCE, Loop, speeds
from wmr_drive.core.link_watch import LinkWatch
from wmr_drive.core.state_machine import Reset, StartTrajectory, State
from wmr_drive.runtime.api import CommandError
from wmr_drive.runtime.trajectory_specs import parse_trajectory

LINE = {"kind": "line", "start": [0, 0], "end": [10, 0], "speed": 0.5}


def link(state: str = "connected", **kw: object) -> LinkStatus:
    return LinkStatus(name="CAN test can0", state=state, **kw)  # type: ignore[arg-type]


def tracking_loop() -> Loop:
    loop = Loop()
    loop.arm()
    loop.core.submit(StartTrajectory(parse_trajectory(LINE)))
    for _ in range(20):
        loop.cycle()
    assert loop.core.state == State.TRACKING
    return loop


def test_a_lost_link_faults_in_that_step_naming_the_link_and_zeroes_both_wheels() -> None:
    loop = tracking_loop()
    loop.port.link = link("lost", error="send of 0x00D: BrokenPipeError: [Errno 32] Broken pipe", losses=1)
    calls = loop.cycle()
    assert loop.core.state == State.FAULT
    assert loop.core.fault == "link CAN test can0 lost: send of 0x00D: BrokenPipeError: [Errno 32] Broken pipe"
    assert [c for c in calls_of(calls) if c[1] != "poll" and c[1] != "end_cycle"][:6] == STOP_SEQUENCE
    assert all(v == 0.0 for _, v in speeds(calls))
    status = loop.core.status()
    assert status.link == "lost" and status.links[0]["state"] == "lost"


def test_the_return_of_the_link_re_synchronises_and_reset_waits_for_both_drives_to_report() -> None:
    loop = tracking_loop()
    loop.port.link = link("lost", error="x", losses=1)
    loop.cycle()
    loop.port.link = link("reconnecting", error="x", losses=1)
    loop.cycle()
    with pytest.raises(CommandError, match="cannot reset: link CAN test can0 reconnecting: x"):
        fut = loop.core.submit(Reset())
        loop.cycle()
        fut.result(0)
    loop.port.link = link("connected", error="x", losses=1, reconnects=1)
    loop.right.silent = loop.left.silent = True  # nothing heard over the rebuilt link yet
    calls = loop.cycle()
    assert [c for c in calls_of(calls) if c[1] in ("forget_commands", "disable")] == [
        ("right", "forget_commands"), ("left", "forget_commands"), ("right", "disable"), ("left", "disable")]
    fut = loop.core.submit(Reset())
    loop.cycle()
    with pytest.raises(CommandError, match="link CAN test can0 is back; waiting for both drives to report"):
        fut.result(0)
    loop.right.silent = loop.left.silent = False
    loop.cycle()  # both drives reported after the re-synchronisation
    fut = loop.core.submit(Reset())
    for _ in range(5):
        loop.cycle()
    assert fut.result(0)["ok"] and loop.core.state == State.IDLE


def test_a_link_lost_and_back_between_two_steps_still_faults() -> None:
    loop = tracking_loop()
    loop.port.link = link("connected", error="receive: CanOperationError: x", losses=1, reconnects=1)
    loop.cycle()
    assert loop.core.state == State.FAULT
    assert loop.core.fault == "link CAN test can0 was lost: receive: CanOperationError: x"


def test_a_restart_while_connected_faults_and_never_resumes() -> None:
    loop = tracking_loop()
    loop.port.link = link("connected", restarts=1)
    loop.cycle()
    assert loop.core.state == State.FAULT and "controller restarted after a bus-off" in (loop.core.fault or "")


def test_bus_offs_latch_only_when_three_fall_within_60_s() -> None:
    watch = LinkWatch()
    st = STATUS_BEFORE_CONTACT
    watch.update([link()], 0.0, st, st)
    watch.update([link(bus_offs=1)], 1.0, st, st)
    watch.update([link(bus_offs=2)], 30.0, st, st)
    watch.update([link(bus_offs=3)], 61.5, st, st)  # the first is 60.5 s old: two within the window
    assert watch.latched is None
    watch.update([link(bus_offs=4)], 70.0, st, st)
    assert watch.latched is not None and "3 bus-offs within 60 s" in watch.latched
    assert watch.reset_blocker() == watch.latched
    watch.update([link(bus_offs=4)], 500.0, st, st)
    assert watch.reset_blocker() == watch.latched  # only a restart clears it


def test_a_reboot_faults_naming_the_drive_and_reseeds_the_odometry() -> None:
    loop = tracking_loop()
    loop.right.status_value = dataclasses.replace(loop.right.status_value, rebooted="boot-up frame")
    loop.right.silent = True  # a rebooted CiA 402 drive sends nothing until it is configured again
    loop.cycle()
    assert loop.core.state == State.FAULT and loop.core.fault == "right drive rebooted (boot-up frame)"
    assert not loop.core.odometry.seeded


def test_an_impossible_wheel_angle_step_reseeds_instead_of_moving_the_pose() -> None:
    loop = tracking_loop()
    before = loop.core.odometry.pose
    fb = loop.right.feedback_value
    assert fb is not None
    loop.right.angle_rad = fb.angle_rad - 1000.0  # the counter restarted: the next reading jumps back
    loop.cycle()
    assert loop.core.state == State.FAULT and "right wheel: angle jumped by" in (loop.core.fault or "")
    assert loop.core.counters["encoder_jumps"] == 1
    after = loop.core.odometry.pose
    assert abs(after[0] - before[0]) < 0.02 and abs(after[2] - before[2]) < 1e-3


def test_a_rebooted_drive_need_not_report_for_the_re_synchronisation() -> None:
    watch = LinkWatch()
    quiet = dataclasses.replace(STATUS_BEFORE_CONTACT, rebooted="boot-up frame")  # sends nothing yet
    alive = dataclasses.replace(STATUS_BEFORE_CONTACT, alive_stamp_s=2.5)
    watch.update([link()], 0.0, alive, quiet)
    watch.update([link("lost", error="x", losses=1)], 1.0, alive, quiet)
    watch.update([link(error="x", losses=1, reconnects=1)], 2.0, alive, quiet)
    assert watch.reset_blocker() is None  # the other one reported (2.5 s); the reset configures the rebooted one
