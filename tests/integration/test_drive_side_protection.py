"""Drive-side protection armed at bring-up, and keep-alives that only the control loop sends.

- CiA 402: the daemon writes 0x6007 = 3 after NMT start, so an emulated drive that loses the
  daemon's heartbeat (its 0x1016 consumer) quick-stops by itself, here with the bus cut off so
  that no quick stop from the daemon can reach it;
- an SDO abort on exactly the object of the field report (a TPDO mapping entry) fails start-up
  within 0.5 s naming wheel, node, object and abort code;
- SYNC, the master heartbeat and setpoints go out only from a control cycle: drivers start no
  sending thread (CAN), and the RoboClaw I/O thread sends only what `end_cycle` handed it.
"""

from __future__ import annotations

import threading
import time
import uuid
from pathlib import Path
from typing import Any

import can

from drivers.can_port import CanPort
from drivers.cia402 import Cia402Drive
from drivers.odrive import OdriveAxis
from drivers.roboclaw import RoboclawMotor, RoboclawPort
from drivers.roboclaw.transport import InProcessTransport
from tests.unit.test_roboclaw_driver import FakeController
from wmr_drive.cli.app import simulate
from wmr_drive.config import load

REPO = Path(__file__).resolve().parents[2]
DIAGONAL = {"kind": "line", "start": [0, 0], "end": [10, 10], "speed": 0.1}
IDEAL = ["sim.motor_time_constant_s=0", "sim.encoder_counts_per_rev=0"]


def test_a_drive_cut_off_from_the_daemon_quick_stops_by_itself_as_0x6007_tells_it() -> None:
    seen: dict[str, Any] = {"states": set()}

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        k = round(t_s * 100)
        if k == 150:
            seen["armed"] = {w: a.armed for w, a in robot.axes.items()}
            seen["option"] = {w: a.node.sdo[0x6007].raw for w, a in robot.axes.items()}
            robot.faults.set("bus_stopped", True)  # nothing from the daemon reaches the drives now
        if k > 150:
            seen["states"] |= {a.state_name for a in robot.axes.values()}
        if k == 250:
            seen["after"] = {w: (a.state_name, a.vel_setpoint_rev_s, a.counters["heartbeat_timeouts"])
                             for w, a in robot.axes.items()}

    simulate(load(REPO / "config" / "sim-cia402.yaml", IDEAL), DIAGONAL, 2.6, on_cycle=on_cycle)
    assert seen["armed"] == {"right": True, "left": True}
    assert seen["option"] == {"right": 3, "left": 3}  # written by the daemon at bring-up
    # Quick stop (not FAULT, the EDS default 1): the consumer timed out and the drive braked to standstill.
    assert seen["after"] == {"right": ("SWITCH_ON_DISABLED", 0.0, 1), "left": ("SWITCH_ON_DISABLED", 0.0, 1)}
    assert "FAULT" not in seen["states"]


def test_the_field_report_an_abort_on_a_tpdo_mapping_entry_fails_start_up_within_0_5_s() -> None:
    seen: dict[str, Any] = {}

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        if not seen:
            robot.axes["right"].refuse_writes[(0x1A01, 2)] = 0x0604_0041  # velocity actual into TPDO2
            seen["armed"] = False
        seen["armed"] = seen["armed"] or any(a.armed for a in robot.axes.values())
        if core.state == "FAULT" and "fault_t_s" not in seen:
            seen["fault_t_s"] = t_s

    summary = simulate(load(REPO / "config" / "sim-cia402.yaml", IDEAL), DIAGONAL, 1.0, on_cycle=on_cycle)
    assert summary["startup_failure"] == (
        "arming failed: right drive: error 0x06040041 (node 1: bring-up failed: SDO abort 0x06040041 (object "
        "cannot be mapped to the PDO) on write 0x1A01:02 (TPDO2 entry 2 = 0x606C:00 Velocity actual value)), "
        "state BRING_UP_FAILED")
    assert seen["fault_t_s"] <= 0.5
    assert not seen["armed"]


def test_can_drivers_send_nothing_between_control_cycles() -> None:
    channel = f"keepalive-{uuid.uuid4().hex}"
    wire = can.Bus(interface="virtual", channel=channel)
    threads_before = set(threading.enumerate())
    ports = [CanPort(can.Bus(interface="virtual", channel=channel)) for _ in range(2)]
    drives: list[Any] = [Cia402Drive("right", ports[0], 1), Cia402Drive("left", ports[0], 2),
                         OdriveAxis("right", ports[1], 3), OdriveAxis("left", ports[1], 4)]
    try:
        assert set(threading.enumerate()) == threads_before  # no sender of their own
        for k in range(20):
            now_s = k * 0.01
            for port in ports:
                port.poll(now_s)
            for drive in drives:
                if k == 0:
                    drive.request_enable(now_s)
                drive.set_wheel_speed(0.0, now_s)
            for port in ports:
                port.end_cycle(now_s)
        sent = 0
        while wire.recv(0) is not None:
            sent += 1
        assert sent >= 20  # SYNC every cycle at least
        time.sleep(0.3)  # the loop stalls: a stalled loop must stop every keep-alive
        assert wire.recv(0) is None
    finally:
        for port in ports:
            port.close()
        wire.shutdown()


def test_the_roboclaw_io_thread_sends_only_what_a_control_cycle_handed_it() -> None:
    ctl = FakeController()
    port = RoboclawPort(InProcessTransport(ctl.handle, 115200), 115200, threaded=True, period_s=0.01)
    right = RoboclawMotor("right", port, 0x80, "M1", 4096)
    RoboclawMotor("left", port, 0x80, "M2", 4096, direction=-1)
    try:
        right.request_enable(0.0)
        for k in range(10):
            port.poll(k * 0.01)
            right.set_wheel_speed(0.0, k * 0.01)
            port.end_cycle(k * 0.01)
            time.sleep(0.01)
        time.sleep(0.1)
        writes = len(ctl.speed_commands)
        assert 1 <= writes <= 10  # at most one 37 packet per cycle handed over
        requests = len(ctl.log)
        time.sleep(0.3)  # no cycle: the I/O thread stays idle, the controller's serial timeout will stop it
        assert len(ctl.log) == requests
    finally:
        port.close()
