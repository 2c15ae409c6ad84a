"""The loop around the state machine (runtime.control.ControlCore) on fake drives and a fake port.

What goes out, in which order, in one cycle; futures (cancelled, timed out, pending until arming
ends); exception safety of the stop path; shutdown. No CAN, serial or Zenoh module is imported.
"""

from __future__ import annotations

import math
import subprocess
import sys
from concurrent.futures import Future
from pathlib import Path
from typing import Any

import pytest

from drivers.base import Port, WheelDrive, WheelFeedback
from tests.fakes import Call, FakeDrive, FakePort, calls_of, fake_pair
from tests.unit.test_state_machine import GEOMETRY, LINE, params
from wmr_drive.core.state_machine import CmdVel, EStop, Reset, SetPose, State, Stop
from wmr_drive.runtime.api import CommandError
from wmr_drive.runtime.commands import CoreCommands
from wmr_drive.runtime.control import ControlCore
from wmr_drive.runtime.runners import run_lockstep
from wmr_drive.runtime.trajectory_specs import PrebuiltWaypoints

REPO = Path(__file__).resolve().parents[2]
STOP_SEQUENCE = [
    ("right", "forget_commands"), ("left", "forget_commands"),
    ("right", "set_wheel_speed"), ("left", "set_wheel_speed"),
    ("right", "disable"), ("left", "disable"),
]


class Loop:
    """A ControlCore on two fake drives sharing one fake port, cycled at 100 Hz by hand."""

    def __init__(self, **overrides: Any) -> None:
        self.right, self.left, self.port, self.calls = fake_pair()
        self.t_s = 0.0
        self.core = ControlCore(params(**overrides), GEOMETRY, self.right, self.left, [self.port],
                                clock=lambda: self.t_s, wall_clock=lambda: 1.7e9 + self.t_s)

    def cycle(self, dt_s: float = 0.01) -> list[Call]:
        """One cycle; returns the calls it made."""
        if self.core.stats.cycles or self.calls:
            self.t_s = round(self.t_s + dt_s, 9)
        start = len(self.calls)
        self.core.cycle(self.t_s)
        self.core.stats.record(0.0, 0.0, dt_s)
        return self.calls[start:]

    def arm(self) -> None:
        self.cycle()
        self.cycle()  # the port delivered "armed" at this poll
        assert self.core.state == State.IDLE


def speeds(calls: list[Call]) -> list[tuple[str, float]]:
    return [(who, args[0]) for who, method, args in calls if method == "set_wheel_speed"]


def test_the_fakes_implement_the_drive_and_port_protocols() -> None:
    drive: WheelDrive = FakeDrive("right")
    port: Port = FakePort("port")
    assert isinstance(drive, WheelDrive) and isinstance(port, Port)


def test_the_state_machine_tests_import_no_can_serial_or_zenoh_module() -> None:
    code = (
        "import sys, tests.fakes, tests.unit.test_state_machine, tests.unit.test_state_machine_loop\n"
        "import tests.unit.test_state_machine_reset\n"
        "print(sorted({m.split('.')[0] for m in sys.modules} & {'can', 'canopen', 'serial', 'zenoh', 'sim_bus'}))\n"
    )
    result = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=60,
                            check=True)
    assert result.stdout.strip() == "[]", result.stdout + result.stderr


# ---------------------------------------------------------------------------- order of the calls
def test_the_first_cycle_reads_then_requests_enable_then_sends_zero_then_ends_the_cycle() -> None:
    loop = Loop()
    calls = loop.cycle()
    assert calls_of(calls, reads=True) == [
        ("port", "poll"), ("right", "feedback"), ("left", "feedback"), ("right", "status"), ("left", "status"),
        ("right", "request_enable"), ("left", "request_enable"),
        ("right", "set_wheel_speed"), ("left", "set_wheel_speed"), ("port", "end_cycle"),
    ]
    assert speeds(calls) == [("right", 0.0), ("left", 0.0)]
    assert loop.core.state == State.STARTING


def test_an_armed_cycle_sends_the_limited_speeds_then_ends_the_cycle() -> None:
    loop = Loop()
    loop.arm()
    loop.core.submit(CmdVel(0.2, 0.0, loop.t_s))
    calls = loop.cycle()
    assert calls_of(calls) == [("port", "poll"), ("right", "set_wheel_speed"), ("left", "set_wheel_speed"),
                               ("port", "end_cycle")]
    (_, right), (_, left) = speeds(calls)
    assert right == pytest.approx(1.0) and left == pytest.approx(1.0)  # 100 rad/s^2 * 10 ms: the limiter's step
    sample = loop.core.latest_sample()
    assert sample is not None and sample.right_cmd_rad_s == right and sample.state == "TELEOP"


@pytest.mark.parametrize("cause", ["silent", "error", "stall"])
def test_a_fault_cycle_forgets_zeroes_disables_then_keeps_sending_zero(cause: str) -> None:
    loop = Loop()
    loop.arm()
    loop.core.submit(CmdVel(0.2, 0.0, loop.t_s))
    for _ in range(5):
        loop.cycle()
    dt_s = 0.01
    if cause == "silent":
        loop.right.silent = True
        dt_s = 0.06  # (still within the stall limit) feedback older than 50 ms
    elif cause == "error":
        loop.left.error = (0x40, "MOTOR_FAILED")
    else:
        dt_s = 0.25
    calls = loop.cycle(dt_s)
    assert loop.core.state == State.FAULT
    assert calls_of(calls) == [("port", "poll"), *STOP_SEQUENCE, ("right", "set_wheel_speed"),
                               ("left", "set_wheel_speed"), ("port", "end_cycle")]
    assert all(speed == 0.0 for _, speed in speeds(calls))
    expected = {"silent": "right wheel: feedback lost (60 ms old, limit 50 ms)",
                "error": "left drive: error 0x00000040 (MOTOR_FAILED), state ERROR",
                "stall": "control loop stalled for 0.250 s (limit 0.200 s)"}[cause]
    assert loop.core.fault == expected and loop.core.state_changed.is_set()


# ---------------------------------------------------------------------------- exception safety
def test_one_drive_raising_on_the_stop_path_never_keeps_the_other_moving() -> None:
    loop = Loop()
    loop.arm()
    loop.right.raises = {"forget_commands": OSError("bus off"), "disable": OSError("bus off")}
    fut = loop.core.submit(EStop())
    calls = loop.cycle()
    assert fut.result(timeout=0) == {"ok": True, "state": "ESTOP"}
    assert [c for c in calls_of(calls) if c[0] == "left"] == [
        ("left", "forget_commands"), ("left", "set_wheel_speed"), ("left", "disable"), ("left", "set_wheel_speed"),
    ]
    assert loop.core.counters["stop_errors"] == 2
    loop.cycle()  # the loop runs on
    assert loop.core.state == State.ESTOP


def test_the_emergency_stop_from_another_thread_is_exception_safe_per_drive() -> None:
    loop = Loop()
    loop.arm()
    loop.right.raises = {"forget_commands": OSError("x"), "set_wheel_speed": OSError("x"), "disable": OSError("x")}
    start = len(loop.calls)
    loop.core.emergency_stop_from_other_thread(loop.t_s)
    assert calls_of(loop.calls[start:]) == [*STOP_SEQUENCE, ("port", "end_cycle")]
    assert loop.core.counters["stop_errors"] == 3


def test_a_reset_whose_bring_up_raises_fails_and_the_loop_runs_on() -> None:
    loop = Loop()
    loop.arm()
    loop.core.submit(EStop())
    loop.cycle()
    loop.right.raises = {"request_enable": OSError("bus off")}
    fut = loop.core.submit(Reset())
    calls = loop.cycle()
    with pytest.raises(CommandError, match=r"^reset: OSError: bus off$"):
        fut.result(timeout=0)
    assert ("left", "request_enable") not in calls_of(calls)  # as before: the bring-up stopped at the first failure
    assert loop.core.counters["command_errors"] == 1 and loop.core.state == State.ESTOP
    loop.right.raises = {}
    fut = loop.core.submit(Reset())  # not stuck in "re-arming already in progress"
    loop.cycle()
    loop.cycle()
    assert fut.result(timeout=0) == {"ok": True, "state": "IDLE"}


def test_a_bring_up_raising_at_start_up_propagates_to_the_runner() -> None:
    loop = Loop()
    loop.left.raises = {"request_enable": OSError("no such device")}
    with pytest.raises(OSError, match="no such device"):
        loop.cycle()


# ---------------------------------------------------------------------------- futures
def test_a_reset_is_answered_only_when_arming_completes() -> None:
    loop = Loop()
    loop.arm()
    loop.right.silent = True
    loop.cycle(0.06)
    assert loop.core.state == State.FAULT
    refused = loop.core.submit(Reset())
    loop.cycle()
    with pytest.raises(CommandError, match=r"^cannot reset: right wheel: feedback lost$"):
        refused.result(timeout=0)
    loop.right.silent = False
    fut = loop.core.submit(Reset())
    calls = loop.cycle()
    assert not fut.done() and ("right", "request_enable") in calls_of(calls)
    loop.cycle()
    assert fut.result(timeout=0) == {"ok": True, "state": "IDLE"} and loop.core.fault is None


def test_a_cancelled_command_is_never_applied() -> None:
    loop = Loop()
    loop.arm()
    fut = loop.core.submit(SetPose(100.0, 0.0, 0.0))
    assert fut.cancel()
    loop.cycle()
    assert loop.core.odometry.x_m == 0.0 and loop.core.counters["commands"] == 1


def test_a_command_that_timed_out_is_withdrawn_and_never_applied_later() -> None:
    loop = Loop()
    loop.arm()
    commands = CoreCommands(loop.core, reply_timeout_s=0.01)  # nobody cycles while it waits
    with pytest.raises(CommandError, match="not applied"):
        commands.set_pose(100.0, 0.0, 0.0)
    loop.cycle()
    assert loop.core.odometry.x_m == 0.0


def test_bad_and_unknown_commands_are_answered_and_never_kill_the_loop() -> None:
    loop = Loop()
    loop.arm()
    unknown = loop.core.submit("reset")  # type: ignore[arg-type]
    bad = loop.core.submit(SetPose(math.inf, 0.0, 0.0))
    ok = loop.core.submit(Stop())
    loop.cycle()
    with pytest.raises(CommandError, match=r"^unknown command 'reset'$"):
        unknown.result(timeout=0)
    with pytest.raises(CommandError, match=r"^pose: ValueError: pose: expected finite numbers"):
        bad.result(timeout=0)
    assert ok.result(timeout=0) == {"ok": True, "state": "IDLE", "stop_s": 0.0}
    assert loop.core.counters["command_errors"] == 1 and loop.core.counters["commands"] == 3


def test_no_command_queued_before_a_fault_goes_out_after_it() -> None:
    loop = Loop(cmd_vel_timeout_s=0.0)
    loop.arm()
    loop.core.submit(CmdVel(0.3, 0.0, loop.t_s))
    for _ in range(5):
        loop.cycle()
    loop.right.silent = True
    setpoint = loop.core.submit(CmdVel(0.5, 0.0, loop.t_s))  # queued in the cycle that faults
    calls = loop.cycle(0.06)
    assert setpoint.result(timeout=0) == {"ok": True}  # applied first, then dropped by the fault
    assert calls_of(calls)[1:7] == STOP_SEQUENCE and all(v == 0.0 for _, v in speeds(calls))
    loop.right.silent = False
    loop.cycle()
    loop.core.submit(Reset())
    start = len(loop.calls)
    for _ in range(20):
        loop.cycle()
    assert loop.core.state == State.IDLE
    assert all(v == 0.0 for _, v in speeds(loop.calls[start:]))  # re-armed from zero velocity


# ---------------------------------------------------------------------------- shutdown, events, status
def test_shutdown_sends_zero_and_disable_then_stops() -> None:
    loop = Loop()
    loop.arm()
    loop.core.submit(CmdVel(0.2, 0.0, loop.t_s))
    loop.cycle()
    late: Future[dict[str, Any]] = loop.core.submit(Stop())
    loop.core.request_shutdown()
    assert loop.core.shutdown_requested
    calls = loop.cycle()
    assert calls_of(calls) == [("port", "poll"), *STOP_SEQUENCE, ("port", "end_cycle")]
    assert all(v == 0.0 for _, v in speeds(calls))
    assert loop.core.state == State.STOPPING and loop.core.stopped.is_set()
    with pytest.raises(CommandError, match=r"^the daemon is shutting down$"):
        late.result(timeout=0)
    assert loop.core.counters["commands"] == 1  # the one before the shutdown


def test_every_cycle_publishes_a_numbered_sample_and_state_changes_are_signalled() -> None:
    loop = Loop()
    ready = loop.core.sample_event()
    loop.cycle()
    first = loop.core.latest_sample()
    assert first is not None and first.seq == 1 and first.wall_time_s == 1.7e9 and first.state == "STARTING"
    assert ready.is_set() and not loop.core.state_changed.is_set()
    loop.cycle()
    second = loop.core.latest_sample()
    assert second is not None and second.seq == 2 and second is not first and second.state == "IDLE"
    assert loop.core.state_changed.is_set()


def test_a_sample_consumer_is_called_with_the_latest_sample_and_its_errors_never_reach_the_loop() -> None:
    loop = Loop()
    seen: list[int] = []

    def consumer(sample: Any) -> None:
        seen.append(sample.seq)
        if sample.seq == 3:
            raise RuntimeError("a broken publisher")

    call = CoreCommands(loop.core).sample_call(0.02, consumer)  # 50 Hz of a 100 Hz loop
    for _ in range(6):
        loop.cycle()  # lock-step: called inline, after the cycle
    assert seen == [1, 3, 5]
    assert loop.core.counters["sample_call_errors"] == 1
    call()  # ends the calls
    for _ in range(4):
        loop.cycle()
    assert seen == [1, 3, 5]


def test_the_realtime_runner_calls_sample_consumers_after_the_cycle_time_is_taken() -> None:
    from wmr_drive.runtime.runners import RealtimeRunner

    loop = Loop()
    fake_now = [0.0]

    def clock() -> float:
        return fake_now[0]

    def sleep(dt_s: float) -> None:
        fake_now[0] += dt_s

    seen: list[tuple[int, int]] = []

    def slow_consumer(sample: Any) -> None:
        seen.append((sample.seq, loop.core.stats.cycles))
        fake_now[0] += 0.003  # 3 ms of puts: after the cycle, so neither its compute nor an overrun
        if len(seen) == 5:
            loop.core.request_shutdown()

    loop.core.sample_call(0.02, slow_consumer)
    runner = RealtimeRunner(loop.core, clock=clock, sleep=sleep)
    runner._loop()  # on this thread, on the fake clock: until the shutdown's cycle stopped the drives
    # Each call saw its cycle already recorded (cycles == seq), every second cycle (50 of 100 Hz).
    assert seen == [(1, 1), (3, 3), (5, 5), (7, 7), (9, 9)]
    summary = loop.core.stats.summary()
    assert summary["cycle_p99_us"] == 0.0 and loop.core.stats.overruns == 0
    assert summary["lateness_max_us"] == 0.0  # 3 ms of a 10 ms period: the next deadline still met


def test_the_status_snapshot_names_the_state_drives_and_counters() -> None:
    loop = Loop()
    loop.arm()
    loop.port.counter_values = {"bad_frames": 2, "ignored_frames": 5}
    loop.core.submit(SetPose(1.0, 0.0, 0.0))
    loop.cycle()
    snap = loop.core.status()
    assert snap.state == "IDLE" and type(snap.state) is str and snap.fault is None
    assert snap.drives["right"] == {"state": "CLOSED_LOOP", "error": 0, "error_text": "", "armed": True, "info": "",
                                    "rebooted": ""}
    assert snap.counters == {"faults": 0, "commands": 1, "overruns": 0, "bad_frames": 2, "ignored_frames": 5}
    assert snap.loop["rate_hz"] == 100.0 and snap.trajectory is None


def test_cmd_vel_is_validated_on_the_callers_thread() -> None:
    loop = Loop()
    with pytest.raises(CommandError, match=r"^cmd_vel: robot is STARTING, not armed$"):
        loop.core.set_cmd_vel(0.1, 0.0)
    loop.arm()
    with pytest.raises(CommandError, match="finite"):
        loop.core.set_cmd_vel(math.nan, 0.0)
    with pytest.raises(CommandError, match=r"\|v_m_s\| 2.0 exceeds limit 1.5"):
        loop.core.set_cmd_vel(2.0, 0.0)
    with pytest.raises(CommandError, match=r"\|omega_rad_s\| -7.0 exceeds limit 6.0"):
        loop.core.set_cmd_vel(0.0, -7.0)
    arrival_s = loop.t_s  # the core's clock stamps the setpoint on arrival, before the cycle
    fut = loop.core.set_cmd_vel(0.1, 0.0)
    loop.cycle()
    assert fut.result(timeout=0) == {"ok": True} and loop.core.machine.cmd_vel == CmdVel(0.1, 0.0, arrival_s)
    assert loop.t_s > arrival_s


def test_trajectories_are_validated_and_waypoints_built_on_the_callers_thread() -> None:
    loop = Loop()
    with pytest.raises(CommandError, match=r"^trajectory: speed"):
        loop.core.validate_trajectory({**LINE, "speed": 99.0})
    source = loop.core.validate_trajectory({"kind": "waypoints", "points": [[0, 0], [1, 0], [1, 1]], "speed": 0.2})
    assert isinstance(source, PrebuiltWaypoints) and source.trajectory.kind == "waypoints"
    commands = CoreCommands(loop.core)
    loop.arm()
    assert loop.core.hold_still().final_pose == (0.0, 0.0, 0.0)
    assert loop.core.running_config() == {}
    with pytest.raises(CommandError, match="not applied"):
        CoreCommands(loop.core, reply_timeout_s=0.0).start_trajectory(LINE)
    assert commands.status().state == "IDLE"


def test_run_lockstep_cycles_the_loop_until_the_duration() -> None:
    loop = Loop()
    seen: list[float] = []
    cycles = run_lockstep(loop.core, seen.append, 0.1)
    assert cycles == 11 and seen == pytest.approx([k * 0.01 for k in range(11)])
    assert loop.core.state == State.IDLE and loop.core.stats.cycles == 11


def test_odometry_in_the_loop_integrates_what_the_drives_report() -> None:
    loop = Loop(cmd_vel_timeout_s=0.0)
    loop.arm()
    loop.core.submit(CmdVel(0.2, 0.0, loop.t_s))
    for _ in range(100):
        loop.cycle()
    assert loop.core.odometry.x_m > 0.1 and abs(loop.core.odometry.y_m) < 1e-9
    fb = loop.right.feedback()
    assert isinstance(fb, WheelFeedback) and fb.speed_rad_s == pytest.approx(2.0)
