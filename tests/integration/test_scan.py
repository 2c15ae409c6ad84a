"""`wmr-drive scan` against emulated devices: two ODrive 0.6 axes and a CiA 402 drive on one bus
(the simulator's socketcand hub, or a python-can virtual channel), a RoboClaw on a pseudo-terminal.

The scan is read-only: its frame log (--can-log, sent frames are Tx) holds only read requests,
ODrive Get_Version and Get_Bus_Voltage_Current (remote frames) and SDO upload requests, and
nothing is enabled afterwards. Real time: the emulated devices run on threads, the scan listens
and waits on the wall clock.
"""

from __future__ import annotations

import json
import struct
import threading
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import can
import pytest

from drivers.cia402 import DEFAULT_EDS_PATH
from sim_bus.cia402 import Cia402DriveSim, Cia402Mount
from sim_bus.odrive.axis import AxisMount
from sim_bus.odrive.axis06 import Odrive06Mount
from sim_bus.robot import SimParams, SimRobot
from sim_bus.runner import RealtimeSim, SimServer
from wmr_drive.cli.main import main

pytestmark = pytest.mark.realtime
VENDOR_ID, PRODUCT_CODE, REVISION, SERIAL = 0x000000FB, 0x00060001, 0x00020003, 0x12345678
DEVICE_NAME = "Acme VelDrive 402"  # longer than 4 bytes: a segmented upload
IDENTITY_OBJECTS = {(0x1000, 0), (0x1018, 1), (0x1018, 2), (0x1018, 3), (0x1018, 4), (0x1008, 0)}


def vendor_eds(tmp_path: Path, heartbeat_ms: int) -> str:
    """The generic CiA 402 EDS made into a vendor's: identity values, a device name, a producer heartbeat."""
    text = Path(DEFAULT_EDS_PATH).read_text(encoding="utf-8")
    sections = {"[1018sub1]": VENDOR_ID, "[1018sub2]": PRODUCT_CODE, "[1018sub3]": REVISION, "[1018sub4]": SERIAL,
                "[1017]": heartbeat_ms}
    out, current = [], ""
    for line in text.splitlines():
        if line.startswith("["):
            current = line.strip()
        if current in sections and line.startswith("DefaultValue="):
            line = f"DefaultValue=0x{sections[current]:08X}"
        out.append(line)
    out += ["", "[1008]", "ParameterName=Manufacturer device name", "ObjectType=0x7", "DataType=0x0009",
            "AccessType=const", f"DefaultValue={DEVICE_NAME}", "PDOMapping=0", ""]
    path = tmp_path / "vendor.eds"
    path.write_text("\n".join(out), encoding="utf-8")
    return str(path)


class Cia402Pump:
    """One emulated CiA 402 drive on its own end of a virtual channel, run in real time on a thread."""

    def __init__(self, channel: str, mount: Cia402Mount) -> None:
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.drive = Cia402DriveSim("cia", mount, lambda: (0.0, 0.0))
        self._stop = threading.Event()
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="test-cia402-pump", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            t_s = time.monotonic() - self._t0
            while (msg := self.bus.recv(0)) is not None:
                self.drive.handle_frame(msg.arbitration_id, bytes(msg.data), t_s, is_remote_frame=msg.is_remote_frame)
            self.drive.update(t_s)
            for can_id, data, _ in self.drive.take_frames(t_s):
                self.bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
            self._stop.wait(0.001)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.bus.shutdown()


def _two_odrives(right: int, left: int) -> SimParams:
    return SimParams(right_axis=Odrive06Mount(node_id=right, product="s1", fw_version=(0, 6, 10)),
                     left_axis=Odrive06Mount(node_id=left, direction=-1, product="pro", fw_version=(0, 6, 11)),
                     bus_voltage_v=23.8)


@contextmanager
def virtual_bus(params: SimParams, cia_mount: Cia402Mount | None) -> Iterator[tuple[str, SimRobot]]:
    """Two emulated ODrive axes (a SimRobot) and optionally a CiA 402 drive on a fresh virtual channel."""
    channel = f"scan-{uuid.uuid4().hex}"
    sim_bus = can.Bus(interface="virtual", channel=channel)
    robot = SimRobot(params, sim_bus)
    pump = Cia402Pump(channel, cia_mount) if cia_mount is not None else None
    try:
        with RealtimeSim(robot):
            yield channel, robot
    finally:
        if pump is not None:
            pump.close()
        sim_bus.shutdown()


def scan_json(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, dict[str, Any]]:
    code = main(["scan", "--json", *args])
    out = capsys.readouterr().out
    return code, json.loads(out) if code == 0 else {}


def sent_frames(log: Path) -> list[can.Message]:
    return [m for m in can.LogReader(str(log)) if not m.is_rx]


def assert_read_only(sent: list[can.Message], odrive_nodes: set[int], canopen_nodes: set[int]) -> None:
    """Exactly one Get_Version and one Get_Bus_Voltage_Current remote frame per ODrive, and SDO upload
    requests only: initiate upload (0x40) of 0x1000 to any node, of 0x1018:1-4 and 0x1008 to the nodes
    found, upload segment requests (0x60/0x70) to those; no NMT, no download, no ODrive command."""
    assert sent, "the scan sent nothing"
    remote = sorted(m.arbitration_id for m in sent if m.is_remote_frame)
    assert remote == sorted([n << 5 for n in odrive_nodes] + [n << 5 | 0x17 for n in odrive_nodes])
    assert all(m.dlc == 0 for m in sent if m.is_remote_frame)
    for m in (m for m in sent if not m.is_remote_frame):
        assert 0x601 <= m.arbitration_id <= 0x67F and m.dlc == 8, m
        node, (index, sub) = m.arbitration_id - 0x600, struct.unpack_from("<HB", m.data, 1)
        if m.data[0] == 0x40:
            assert (index, sub) == (0x1000, 0) or (node in canopen_nodes and (index, sub) in IDENTITY_OBJECTS), m
        else:
            assert m.data[0] in (0x60, 0x70) and node in canopen_nodes, m  # the segments of 0x1008


def test_scan_over_the_sim_hub_lists_two_odrives_and_a_cia402_read_only(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    eds = vendor_eds(tmp_path, heartbeat_ms=100)
    with SimServer(_two_odrives(1, 4)) as server:
        pump = Cia402Pump(server.channel, Cia402Mount(node_id=5, eds_path=eds))
        try:
            log = tmp_path / "scan.asc"
            bus = f"{{interface: socketcand, host: 127.0.0.1, port: {server.port}, channel: can0}}"
            code, doc = scan_json(capsys, "--bus", bus, "--can-log", str(log))
            axes = dict(server.robot.axes)
            cia_state, cia_nmt, cia_counters = pump.drive.state_name, pump.drive.nmt_state, dict(pump.drive.counters)
            odrive_counters = server.robot.counters()
        finally:
            pump.close()
    assert code == 0
    devs = doc["devices"]
    odrives = {d["node_id"]: d for d in devs if d["kind"] == "odrive"}
    assert odrives[1]["firmware"] == "0.6.10" and odrives[1]["hardware"] == "S1"
    assert odrives[4]["firmware"] == "0.6.11" and odrives[4]["hardware"] == "Pro"
    assert all(o["bus_voltage_v"] == pytest.approx(23.8) and o["axis_state"] == "IDLE" for o in odrives.values())
    (cia,) = [d for d in devs if d["kind"] == "cia402"]
    assert cia["node_id"] == 5 and cia["device_type"] & 0xFFFF == 402
    assert (cia["vendor_id"], cia["product_code"], cia["revision"], cia["serial"]) == (
        VENDOR_ID, PRODUCT_CODE, REVISION, SERIAL)
    assert cia["device_name"] == DEVICE_NAME and cia["nmt_state"] == "PRE-OPERATIONAL"
    assert [d for d in devs if d["kind"] == "unknown"] == []  # ODrive node 4's 0x081/0x089 are no CANopen nodes
    sent = sent_frames(log)
    assert_read_only(sent, {1, 4}, {5})
    assert sum(not m.is_remote_frame and m.data[0] == 0x40 for m in sent) == 127 + 6  # sweep, identity of 5
    assert any(m.data[:1] == b"\x60" for m in sent), "0x1008 was not read by segmented upload"
    # nothing enabled: both axes idle, no ODrive command received; the CiA 402 drive still
    # SWITCH_ON_DISABLED in PRE-OPERATIONAL (0x7F), no NMT command, no RPDO, no SDO download
    assert not any(a.armed for a in axes.values())
    assert odrive_counters["right.frames"] == 0 and odrive_counters["left.frames"] == 0
    assert cia_state == "SWITCH_ON_DISABLED" and cia_nmt == 0x7F
    assert cia_counters.get("nmt_commands", 0) == 0 and cia_counters.get("rpdos", 0) == 0


def test_node_0_is_not_asked_on_id_0x000_when_canopen_heartbeats_are_heard(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    eds = vendor_eds(tmp_path, heartbeat_ms=100)
    log = tmp_path / "scan.asc"
    with virtual_bus(_two_odrives(0, 1), Cia402Mount(node_id=7, eds_path=eds)) as (channel, _):
        code, doc = scan_json(capsys, "--bus", f"{{interface: virtual, channel: {channel}}}", "--can-log", str(log))
    assert code == 0
    odrives = {d["node_id"]: d for d in doc["devices"] if d["kind"] == "odrive"}
    assert odrives[0]["firmware"] == "0.6" and odrives[0]["hardware"] is None  # from the layout only
    assert odrives[1]["firmware"] == "0.6.11"
    assert any("node 0" in s and "NMT" in s for s in doc["skipped"])
    assert not any(m.arbitration_id == 0x000 for m in sent_frames(log))
    assert [d["node_id"] for d in doc["devices"] if d["kind"] == "cia402"] == [7]


def test_odrive_0_5_axes_are_listed_by_their_heartbeat_layout_with_their_bus_voltage(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """0.5 does not answer Get_Version: node 0 (0.5 layout) is not asked at all, node 1 is asked in vain."""
    log = tmp_path / "scan.asc"
    params = SimParams(right_axis=AxisMount(node_id=0), left_axis=AxisMount(node_id=1, direction=-1),
                       bus_voltage_v=11.2)
    with virtual_bus(params, None) as (channel, _):
        code, doc = scan_json(capsys, "--bus", f"{{interface: virtual, channel: {channel}}}", "--can-log", str(log))
    assert code == 0
    assert [(d["node_id"], d["firmware"], d["hardware"], d["bus_voltage_v"]) for d in doc["devices"]] == [
        (0, "0.5", None, pytest.approx(11.2)), (1, "0.5", None, pytest.approx(11.2))]
    assert {m.arbitration_id for m in sent_frames(log) if m.is_remote_frame} == {0x020, 0x017, 0x037}
    assert any("node 0 with a 0.5 heartbeat layout" in s for s in doc["skipped"])
    assert sum("below 12.0 V" in w for w in doc["warnings"]) == 2  # an undervolted supply


def test_a_mixed_bus_has_no_phantom_canopen_nodes(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """ODrive node 4 sends on 0x081 and 0x089 (CANopen EMCY ids of nodes 1 and 9): not CANopen nodes."""
    params = SimParams(right_axis=Odrive06Mount(node_id=4), left_axis=Odrive06Mount(node_id=6, direction=-1))
    eds = vendor_eds(tmp_path, heartbeat_ms=0)  # a quiet CANopen node: found by its SDO answer only
    with virtual_bus(params, Cia402Mount(node_id=20, eds_path=eds)) as (channel, _):
        code, doc = scan_json(capsys, "--bus", f"{{interface: virtual, channel: {channel}}}", "--listen-s", "0.6")
    assert code == 0
    kinds = sorted((d["kind"], d.get("node_id", d.get("can_id"))) for d in doc["devices"])
    assert kinds == [("cia402", 20), ("odrive", 4), ("odrive", 6)]
    assert doc["devices"][-1]["nmt_state"] is None  # never heard, only answered


def test_a_quiet_canopen_node_found_by_the_sweep_withholds_the_get_version_on_its_rpdo_id(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """ODrive node 17's Get_Version id 0x220 is RPDO1 of CANopen node 32, which sends no heartbeat:
    the sweep finds it first, so 0x220 is never sent (node 2's Get_Version is)."""
    log = tmp_path / "scan.asc"
    params = SimParams(right_axis=Odrive06Mount(node_id=17), left_axis=Odrive06Mount(node_id=2, direction=-1))
    with virtual_bus(params, Cia402Mount(node_id=32, eds_path=vendor_eds(tmp_path, heartbeat_ms=0))) as (ch, _):
        code, doc = scan_json(capsys, "--bus", f"{{interface: virtual, channel: {ch}}}", "--listen-s", "0.6",
                              "--can-log", str(log))
    assert code == 0
    remote = {m.arbitration_id for m in sent_frames(log) if m.is_remote_frame}
    assert 0x220 not in remote and 2 << 5 in remote
    assert any("Get_Version to ODrive node 17" in s and "node 32" in s for s in doc["skipped"])
    by_kind = sorted((d["kind"], d["node_id"], d.get("firmware")) for d in doc["devices"])
    assert by_kind == [("cia402", 32, None), ("odrive", 2, "0.6.10"), ("odrive", 17, "0.6")]


def test_sdo_ids_an_odrive_reads_as_a_command_are_skipped(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """An SDO request on 0x600 + n is a CANSimple command to ODrive node 48 for n = 1..31: neither the
    sweep nor the identity reads of CANopen node 5 (heard by its heartbeat on 0x705) go out."""
    log = tmp_path / "scan.asc"
    params = SimParams(right_axis=Odrive06Mount(node_id=48), left_axis=Odrive06Mount(node_id=2, direction=-1))
    eds = vendor_eds(tmp_path, heartbeat_ms=100)
    with virtual_bus(params, Cia402Mount(node_id=5, eds_path=eds)) as (channel, robot):
        code, doc = scan_json(capsys, "--bus", f"{{interface: virtual, channel: {channel}}}", "--listen-s", "0.6",
                              "--can-log", str(log))
        counters = robot.counters()
    assert code == 0
    sent = sent_frames(log)
    sdo_ids = {m.arbitration_id for m in sent if not m.is_remote_frame}  # the remote frames: node 48's
    assert not sdo_ids & set(range(0x600, 0x620))
    assert 0x620 in sdo_ids  # node 32: 0x620 is ODrive node 49's, not heard
    assert any("ODrive node 48" in s for s in doc["skipped"])
    assert any("identity of CANopen node 5" in s for s in doc["skipped"])
    (node5,) = [d for d in doc["devices"] if d["kind"] == "unknown"]  # CANopen, identity unread
    assert node5["can_id"] == 0x705 and node5["frames"] >= 1 and node5["canopen"]["nmt_state"] == "PRE-OPERATIONAL"
    assert counters["right.frames"] == 0 and counters["left.frames"] == 0  # no command reached either axis
    assert sorted(d["node_id"] for d in doc["devices"] if d["kind"] == "odrive") == [2, 48]


def test_write_config_fills_in_the_pair_of_odrives(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """The skeleton passes check-config, and `scan --config` of it scans the same bus and finds the same pair."""
    out = tmp_path / "robot.yaml"
    with virtual_bus(_two_odrives(2, 3), None) as (channel, _):
        code, _doc = scan_json(capsys, "--bus", f"{{interface: virtual, channel: {channel}}}", "--listen-s", "0.6",
                               "--write-config", str(out))
        again, doc = scan_json(capsys, "--config", str(out), "--listen-s", "0.6")
    assert again == 0 and [(d["kind"], d["node_id"]) for d in doc["devices"]] == [("odrive", 2), ("odrive", 3)]
    assert code == 0
    from wmr_drive.config import load

    cfg = load(str(out), [])
    assert (cfg.drives.right.node_id, cfg.drives.left.node_id) == (2, 3)  # type: ignore[attr-defined]
    assert cfg.drives.right.firmware == "0.6" and cfg.bus["channel"] == channel  # type: ignore[attr-defined]
    assert "TO MEASURE" in out.read_text(encoding="utf-8")
    assert main(["check-config", str(out)]) == 0
    assert capsys.readouterr().out.strip() == f"{out}: OK"


def test_nothing_found_exits_0_with_the_hints(capsys: pytest.CaptureFixture[str]) -> None:
    channel = f"scan-empty-{uuid.uuid4().hex}"
    assert main(["scan", "--bus", f"{{interface: virtual, channel: {channel}}}", "--listen-s", "0.2",
                 "--answer-wait-s", "0.05"]) == 0
    out = capsys.readouterr().out
    assert "bit rate" in out and "termination" in out and "power" in out


def test_a_bus_that_cannot_be_opened_exits_3_naming_it(capsys: pytest.CaptureFixture[str]) -> None:
    from tests.integration.hub_helpers import free_port

    port = free_port()
    assert main(["scan", "--bus", f"{{interface: socketcand, host: 127.0.0.1, port: {port}, channel: can0}}"]) == 3
    assert f"{port}" in capsys.readouterr().err


def test_a_serial_port_that_cannot_be_opened_exits_3_naming_it(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    port = str(tmp_path / "usb-no-such-roboclaw")
    assert main(["scan", "--serial", port]) == 3
    err = capsys.readouterr().err
    assert f"--serial {port}" in err and "cannot open" in err


@pytest.mark.parametrize("args", [["--bus", "[1, 2]"], ["--bus", "{channel: can0}"], [], ["--listen-s", "0",
                                  "--serial", "/dev/null"], ["--config", "/nonexistent.yaml"]])
def test_bad_arguments_exit_2(capsys: pytest.CaptureFixture[str], args: list[str]) -> None:
    assert main(["scan", *args]) == 2
    assert "wmr-drive scan:" in capsys.readouterr().err


def test_a_roboclaw_on_a_pseudo_terminal_is_found_at_its_address(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """A RoboClaw at 0x82 (M1 right, M2 left) on a pty: found with its version text; the skeleton
    written passes check-config, and `scan --config` of it reads the same port (nothing driven)."""
    from sim_bus.roboclaw.controller import ChannelMount
    from sim_bus.roboclaw.pty_server import PtyRoboclawServer
    from sim_bus.roboclaw.robot import RoboclawSimParams, RoboclawSimRobot

    params = RoboclawSimParams(right=ChannelMount(address=0x82, channel="M1"),
                               left=ChannelMount(address=0x82, channel="M2", direction=-1))
    link, out = str(tmp_path / "roboclaw"), tmp_path / "claw.yaml"
    robot = RoboclawSimRobot(params)
    server = PtyRoboclawServer(robot, link, baudrate=115200).start()
    try:
        code, doc = scan_json(capsys, "--serial", link, "--write-config", str(out))
        again, doc_again = scan_json(capsys, "--config", str(out))
        counters = robot.counters()
    finally:
        server.stop()
    assert code == 0 and again == 0
    (claw,) = doc["devices"]
    assert claw["kind"] == "roboclaw" and claw["port"] == link and claw["address"] == 0x82
    assert "roboclaw" in claw["version"].casefold() and doc_again["devices"] == doc["devices"]
    assert main(["check-config", str(out)]) == 0
    # one Read Version per scan accepted at 0x82, nothing else (no write, no speed command)
    assert (counters["0x82.packets"], counters["0x82.speed_commands"]) == (2, 0), counters
