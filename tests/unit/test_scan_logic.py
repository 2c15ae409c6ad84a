"""The scan's pure parts: classifying what was heard, which requests are safe, identity, report, skeleton."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import pytest
import yaml

from drivers.odrive.bus_watch import canopen_frame
from drivers.odrive.detect import DEFAULT_CANOPEN_LISTEN_S, heartbeat_layout
from wmr_drive.cli.main import main
from wmr_drive.tools.scan import plan
from wmr_drive.tools.scan.canopen_identity import decode_visible_string, identity_from_uploads
from wmr_drive.tools.scan.census import Census
from wmr_drive.tools.scan.report import (
    OdriveFound,
    RoboclawFound,
    attributed_unknown,
    devices,
    document,
    emcy_warnings,
    no_voltage_warning,
    table,
)
from wmr_drive.tools.scan.skeleton import skeleton

HB_06 = bytes.fromhex("0000000001000100")  # error 0, IDLE, procedure SUCCESS, trajectory done
HB_05 = bytes.fromhex("0000000001000080")
ENC = struct.pack("<ff", 0.0, 0.0)


def _odrive_frames(census: Census, node: int, heartbeat: bytes = HB_06, n: int = 3) -> None:
    for _ in range(n):
        census.observe(node << 5 | 0x01, heartbeat)
        census.observe(node << 5 | 0x09, ENC)


def test_odrive_node_4_frames_in_the_emcy_range_make_no_canopen_nodes() -> None:
    census = Census(heartbeat_layout)
    _odrive_frames(census, 4)  # 0x081 and 0x089: EMCY ids of CANopen nodes 1 and 9
    heard = census.result()
    assert list(heard.odrives) == [4] and heard.odrives[4].layout == "0.6"
    assert heard.canopen == {} and heard.unknown == {} and heard.emcy_candidates == {}


def test_canopen_heartbeats_and_boot_ups_are_canopen_emcy_alone_is_not() -> None:
    census = Census(heartbeat_layout)
    census.observe(0x705, b"\x7f")
    census.observe(0x706, b"\x00")
    census.observe(0x089, bytes(8))  # EMCY-looking, from nobody heard
    heard = census.result()
    assert {n: c.nmt_state for n, c in heard.canopen.items()} == {5: "PRE-OPERATIONAL", 6: "BOOTUP"}
    assert heard.emcy_candidates == {9: 1} and heard.unknown == {0x089: 1}
    assert heard.canopen_seen() is not None and "node 5" in str(heard.canopen_seen())


def test_a_heartbeat_without_encoder_frames_or_of_no_layout_is_not_an_odrive() -> None:
    census = Census(heartbeat_layout)
    census.observe(3 << 5 | 0x01, HB_06)  # no encoder estimates
    census.observe(5 << 5 | 0x01, bytes.fromhex("00000000010000FF"))  # neither layout
    census.observe(5 << 5 | 0x09, ENC)
    heard = census.result()
    assert heard.odrives == {}
    assert heard.unknown == {3 << 5 | 0x01: 1, 5 << 5 | 0x01: 1, 5 << 5 | 0x09: 1}


def test_canopen_command_ids() -> None:
    assert plan.canopen_command_node(0x000) == 0  # NMT: every node
    assert plan.canopen_command_node(0x205) == 5 and plan.canopen_command_node(0x505) == 5  # RPDO1, RPDO4
    assert plan.canopen_command_node(0x605) == 5  # SDO request
    assert plan.canopen_command_node(0x185) is None and plan.canopen_command_node(0x705) is None  # device -> host
    assert plan.canopen_command_node(0x017) is None and plan.canopen_command_node(0x200) is None


def test_node_0_get_version_follows_the_bring_up_rule() -> None:
    def reason(layout: str, listened_s: float, seen: str | None) -> str | None:
        (d,) = plan.version_requests({0: layout}, [], listened_s, seen)
        return d.skip_reason

    assert reason("0.6", 1.0, None) is None
    assert "listen" in str(reason("0.6", 0.3, None))
    assert "CANopen traffic" in str(reason("0.6", 1.0, "heartbeat of CANopen node 5"))
    assert "0.5" in str(reason("0.5", 1.0, None))
    (other,) = plan.version_requests({1: "0.6"}, [], 0.1, "heartbeat")
    assert other.send and other.can_id == 0x020  # only node 0's id is NMT


def test_odrive_requests_skip_ids_a_known_canopen_node_reads_as_a_command() -> None:
    # ODrive node 16's Get_Version id 0x200 is nobody's (RPDO1 of node 0); node 17's 0x220 is RPDO1 of node 32
    by_node = {d.node_id: d for d in plan.version_requests({16: "0.6", 17: "0.6"}, [32], 1.0, None)}
    assert by_node[16].send and not by_node[17].send and "node 32" in str(by_node[17].skip_reason)
    # ODrive node 48's Get_Bus_Voltage_Current id 0x617 is an SDO request to CANopen node 23
    (d,) = plan.bus_voltage_requests([48], [23])
    assert d.can_id == 0x617 and not d.send
    assert plan.bus_voltage_requests([48], [22])[0].send


def test_the_sdo_sweep_skips_exactly_the_ids_of_odrive_nodes_heard() -> None:
    assert all(d.send for d in plan.sdo_sweep([0, 1, 44, 52]))
    skipped = [d.node_id for d in plan.sdo_sweep([48, 51]) if not d.send]
    assert skipped == list(range(1, 32)) + list(range(96, 128))  # 0x601-0x61F and 0x660-0x67F
    assert len(plan.sdo_sweep([])) == 127


def test_low_bus_voltage_warns() -> None:
    assert plan.bus_voltage_warning(3, 24.0) is None and plan.bus_voltage_warning(3, None) is None
    assert "11.0 V" in str(plan.bus_voltage_warning(3, 11.0))
    assert plan.bus_voltage_warning(3, 20.0, low_v=22.0) is not None


def test_identity_from_uploads() -> None:
    uploads: dict[tuple[int, int], bytes | None] = {
        (0x1000, 0): struct.pack("<I", 0x00020192), (0x1018, 1): struct.pack("<I", 0xFB),
        (0x1018, 2): None, (0x1008, 0): b"EPOS4 \x00\x00"}
    ident = identity_from_uploads(5, uploads, "OPERATIONAL")
    assert ident.is_cia402 and ident.vendor_id == 0xFB and ident.product_code is None and ident.revision is None
    assert ident.device_name == "EPOS4" and decode_visible_string(b"") is None
    assert not identity_from_uploads(6, {(0x1000, 0): struct.pack("<I", 401)}).is_cia402


def test_devices_and_table() -> None:
    odrive = OdriveFound(node_id=1, layout="0.6", firmware_version="0.6.10", hardware="S1", axis_state="IDLE",
                         bus_voltage_v=24.0)
    odrive05 = OdriveFound(node_id=0, layout="0.5", axis_state="IDLE")
    cia = identity_from_uploads(5, {(0x1000, 0): struct.pack("<I", 0x00020192)})
    io_module = identity_from_uploads(9, {(0x1000, 0): struct.pack("<I", 401)})
    unknown = {0x085: 2, 0x185: 10, 0x123: 4}  # node 5's EMCY and TPDO1 are its own, 0x123 nobody's
    devs = devices([odrive, odrive05], [cia, io_module], [RoboclawFound("/dev/ttyACM0", 0x80, "USB Roboclaw")],
                   unknown)
    assert [d["kind"] for d in devs] == ["odrive", "odrive", "cia402", "unknown", "roboclaw", "unknown"]
    assert devs[0]["firmware"] == "0.5" and devs[1]["firmware"] == "0.6.10" and devs[1]["hardware"] == "S1"
    assert devs[-1] == {"kind": "unknown", "can_id": 0x123, "frames": 4}
    assert attributed_unknown(unknown, [5]) == {0x123: 4}
    text = table(devs, ["a warning"], ["a skipped request"])
    assert "firmware 0.6.10, S1" in text and "warning: a warning" in text and "not sent: a skipped" in text
    assert "bit rate" in table([], [], []) and "hints" in document([], [], []) and "hints" not in document(devs, [], [])


def _odrive_dev(node: int, firmware: str) -> dict[str, object]:
    return {"kind": "odrive", "node_id": node, "firmware": firmware}


def test_skeleton_for_one_pair_of_each_kind() -> None:
    bus = {"interface": "socketcan", "channel": "can0"}
    text, what = skeleton([_odrive_dev(4, "0.6.10"), _odrive_dev(3, "0.5")], bus)
    assert text is not None and "nodes 3 (right) and 4 (left)" in what
    doc = yaml.safe_load(text)
    assert doc["bus"] == bus and doc["drives"]["right"] == {"type": "odrive", "node_id": 3, "gear_ratio": 1.0,
                                                            "direction": 1, "firmware": "0.5"}
    assert doc["drives"]["left"]["firmware"] == "0.6" and "TO MEASURE" in text
    cia = [{"kind": "cia402", "node_id": 2}, {"kind": "cia402", "node_id": 1}]
    text, _ = skeleton(cia, bus)
    assert text is not None and yaml.safe_load(text)["drives"]["left"]["node_id"] == 2
    text, _ = skeleton([{"kind": "roboclaw", "port": "/dev/ttyACM0", "address": 0x81}], None, 38400)
    assert text is not None
    right = yaml.safe_load(text)["drives"]["right"]
    assert (right["address"], right["channel"], right["baudrate"]) == (0x81, "M1", 38400)


@pytest.mark.parametrize("devs", [
    [],
    [{"kind": "odrive", "node_id": 1, "firmware": "0.6"}],
    [{"kind": "odrive", "node_id": 1, "firmware": "0.6"}, {"kind": "cia402", "node_id": 2}],
    [{"kind": "odrive", "node_id": n, "firmware": "0.6"} for n in (1, 2, 3)],
])
def test_skeleton_refuses_anything_but_one_pair(devs: list[dict[str, object]]) -> None:
    text, why = skeleton(devs, {"interface": "socketcan", "channel": "can0"})
    assert text is None and "exactly one pair" in why


def test_odrive_node_56_heartbeat_on_0x701_is_no_canopen_heartbeat() -> None:
    census = Census(heartbeat_layout)
    _odrive_frames(census, 56)  # 0x701: the CANopen heartbeat id of node 1, but 8 bytes and an ODrive's
    census.observe(0x721, b"\x05")  # a CANopen heartbeat (OPERATIONAL) of node 33: ODrive node 57's id, not heard
    census.observe(0x705, b"\x05")  # node 5's would be, but 0x705 is ODrive node 56's: the sweep must find node 5
    heard = census.result()
    assert list(heard.odrives) == [56] and list(heard.canopen) == [33] and heard.unknown == {}
    assert heard.canopen[33].nmt_state == "OPERATIONAL" and heard.canopen[33].heartbeats == 1


def test_sdo_answers_on_the_ids_of_odrive_nodes_44_47_do_not_count() -> None:
    sweep = plan.sdo_sweep([44])
    answers = plan.sdo_answer_nodes(sweep, [44])
    assert 0x581 not in answers and 0x59F not in answers and answers[0x5A0] == 32 and len(answers) == 127 - 31
    assert len(plan.sdo_answer_nodes(sweep, [])) == 127


def test_identity_reads_skip_nodes_whose_sdo_id_an_odrive_reads_as_a_command() -> None:
    reads = {d.node_id: d for d in plan.identity_reads([20, 33], [5, 20], [48])}
    assert sorted(reads) == [5, 20, 33]  # answered or heard, each once
    assert not reads[5].send and "ODrive node 48" in str(reads[5].skip_reason)  # 0x605
    assert not reads[20].send and reads[33].send  # 0x614 is node 48's, 0x621 node 49's (not heard)
    assert all(d.send for d in plan.identity_reads([20], [5], [47, 52]))


ODRIVE_KEYS = {"kind", "node_id", "firmware", "hardware", "axis_state", "error", "bus_voltage_v"}
CIA402_KEYS = {"kind", "node_id", "device_type", "vendor_id", "product_code", "revision", "serial", "device_name",
               "nmt_state"}
ROBOCLAW_KEYS = {"kind", "port", "address", "version"}
UNKNOWN_KEYS = {"kind", "can_id", "frames"}


def test_the_json_fields_of_each_kind() -> None:
    """The fields of docs/commissioning.md "scan" per kind (odrive also bus_voltage_v; a CANopen node of
    another profile is unknown with its identity under `canopen`), and JSON-serialisable."""
    odrive = OdriveFound(node_id=1, layout="0.6", firmware_version="0.6.10", hardware="S1", axis_state="IDLE",
                         bus_voltage_v=23.5)
    cia = identity_from_uploads(5, {(0x1000, 0): struct.pack("<I", 0x00020192)}, "PRE-OPERATIONAL")
    io_module = identity_from_uploads(9, {(0x1000, 0): struct.pack("<I", 401)}, "OPERATIONAL")
    unread = identity_from_uploads(11, {}, None)
    devs = devices([odrive], [cia, io_module, unread], [RoboclawFound("/dev/ttyACM0", 0x80, "USB Roboclaw 2x7a")],
                   {0x089: 2, 0x189: 5, 0x123: 4}, {9: 3})
    keys = [(d["kind"], set(d)) for d in devs]
    assert keys == [("odrive", ODRIVE_KEYS), ("cia402", CIA402_KEYS), ("unknown", UNKNOWN_KEYS | {"canopen"}),
                    ("unknown", UNKNOWN_KEYS | {"canopen"}), ("roboclaw", ROBOCLAW_KEYS), ("unknown", UNKNOWN_KEYS)]
    assert devs[0]["bus_voltage_v"] == 23.5 and devs[1]["device_type"] == 0x00020192
    assert (devs[2]["can_id"], devs[2]["frames"]) == (0x709, 3 + 2 + 5)  # its heartbeats, EMCY and TPDO1
    assert (devs[3]["can_id"], devs[3]["frames"]) == (0x58B, 0)  # answered the sweep only
    assert devs[5] == {"kind": "unknown", "can_id": 0x123, "frames": 4}
    doc = json.loads(json.dumps(document(devs, [], [])))
    assert list(doc) == ["devices", "warnings", "skipped"] and doc["devices"] == devs
    text = table(devs, [], [])
    assert "bus 23.5 V" in text and "not a CiA 402 drive" in text and "device type not read" in text


def test_an_odrive_without_a_bus_voltage_answer_shows_it_unknown() -> None:
    (dev,) = devices([OdriveFound(node_id=0, layout="0.5", axis_state="IDLE")], [], [], {})
    assert dev["bus_voltage_v"] is None and "bus ? V" in table([dev], [], [])


SKELETON_CASES = {
    "odrive": ([_odrive_dev(0, "0.5"), _odrive_dev(1, "0.6.10")], {"interface": "socketcan", "channel": "can0"}),
    "cia402": ([{"kind": "cia402", "node_id": 1}, {"kind": "cia402", "node_id": 2}],
               {"interface": "socketcan", "channel": "can0", "bitrate": 500000}),
    "roboclaw": ([{"kind": "roboclaw", "port": "/dev/serial/by-id/usb-roboclaw", "address": 0x80}], None),
}


@pytest.mark.parametrize("kind", sorted(SKELETON_CASES))
def test_every_skeleton_passes_check_config(kind: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    devs, bus = SKELETON_CASES[kind]
    text, _ = skeleton(devs, bus)
    assert text is not None
    out = tmp_path / f"{kind}.yaml"
    out.write_text(text, encoding="utf-8")
    assert main(["check-config", str(out)]) == 0
    assert capsys.readouterr().out.strip() == f"{out}: OK"
    drives = yaml.safe_load(text)["drives"]
    assert {drives["right"]["type"], drives["left"]["type"]} == {kind}


def test_emcy_of_a_found_canopen_node_warns_emcy_looking_odrive_frames_do_not() -> None:
    census = Census(heartbeat_layout)
    census.observe(0x085, bytes.fromhex("1023110000000000"))  # node 5: 0x2310 continuous over-current
    census.observe(0x089, bytes.fromhex("0000000000000000"))  # node 9: an error reset
    census.observe(0x08A, bytes.fromhex("1023110000000000"))  # "node 10": never found
    heard = census.result()
    warnings = emcy_warnings(heard.emcy_candidates, heard.emcy_last, [5, 9])
    assert len(warnings) == 2 and "node 5" in warnings[0] and "0x2310" in warnings[0] and "0x11" in warnings[0]
    assert "node 9" in warnings[1] and "error reset" in warnings[1]
    assert emcy_warnings(heard.emcy_candidates, heard.emcy_last, []) == []


def test_an_nmt_command_of_another_master_keeps_node_0_unasked_as_at_bring_up() -> None:
    census = Census(heartbeat_layout, canopen_frame)
    _odrive_frames(census, 0)
    census.observe(0x000, b"\x01\x00")  # start all nodes, from another master
    heard = census.result()
    assert list(heard.odrives) == [0] and "NMT command 0x01" in str(heard.canopen_seen())
    (d,) = plan.version_requests({0: "0.6"}, heard.canopen, 1.0, heard.canopen_seen())
    assert not d.send and "NMT" in str(d.skip_reason)
    quiet = Census(heartbeat_layout, canopen_frame)
    _odrive_frames(quiet, 0)
    assert quiet.result().canopen_seen() is None
    assert plan.CANOPEN_LISTEN_S == DEFAULT_CANOPEN_LISTEN_S  # the drivers' listening time before 0x000


def test_the_skeleton_names_what_was_found_in_comments_only() -> None:
    devs = [{"kind": "cia402", "node_id": 3, "device_name": "Evil\nrobot: {id: x}", "vendor_id": 0xFB},
            {"kind": "cia402", "node_id": 4, "device_name": None, "vendor_id": None}]
    text, _ = skeleton(devs, {"interface": "socketcan", "channel": "can0"})
    assert text is not None and "# found: Evil robot: {id: x}, vendor 0x000000FB" in text
    doc = yaml.safe_load(text)
    assert doc["robot"]["id"] == "robot1" and doc["drives"]["right"]["node_id"] == 3
    claw = [{"kind": "roboclaw", "port": "/dev/ttyACM0", "address": 0x80, "version": "USB Roboclaw 2x7a v4.1.34\n"}]
    text, _ = skeleton(claw, None)
    assert text is not None and "# found: USB Roboclaw 2x7a v4.1.34\n" in text


def test_a_missing_bus_voltage_of_a_0_5_axis_over_socketcand_says_why() -> None:
    axis05, axis06 = OdriveFound(node_id=1, layout="0.5"), OdriveFound(node_id=2, layout="0.6")
    assert "remote frames as empty data frames" in no_voltage_warning(axis05, "socketcand")
    assert no_voltage_warning(axis05, "socketcan") == "ODrive node 1: no answer to Get_Bus_Voltage_Current"
    assert "(" not in no_voltage_warning(axis06, "socketcand")
