"""The scan's findings as devices, a table a person reads, the JSON document and hints (pure).

`--json` prints {"devices": [...], "warnings": [...], "skipped": [...]}; each device has `kind`
("odrive", "cia402", "roboclaw", "unknown") and the fields of its kind (docs/commissioning.md).
A CANopen node with another device profile is listed as "unknown" with its identity.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final

from wmr_drive.tools.scan.canopen_identity import CanopenIdentity

# CANopen services a device sends (function code): frames on these ids with a found node's id are its own.
_CANOPEN_DEVICE_SERVICES: Final = (0x080, 0x180, 0x280, 0x380, 0x480, 0x580, 0x700)

NOTHING_FOUND_HINTS: Final = (
    "nothing answered: check the bit rate (bus.bitrate / `ip link set can0 type can bitrate ...` against the drives'),",
    "termination (120 ohm at both ends of the bus: about 60 ohm between CAN_H and CAN_L with power off),",
    "power to the drives (logic supply on, e-stop released) and the CAN_H / CAN_L / GND wiring;",
    "RoboClaw: the port (--serial /dev/serial/by-id/...), packet serial mode and its baud rate.",
)


@dataclass(frozen=True, slots=True)
class OdriveFound:
    node_id: int
    layout: str  # heartbeat layout "0.5" / "0.6"
    firmware_version: str | None = None  # from Get_Version, e.g. "0.6.10"
    hardware: str | None = None  # e.g. "S1"
    axis_state: str | None = None
    error: int = 0
    bus_voltage_v: float | None = None

    @property
    def firmware(self) -> str:
        return self.firmware_version if self.firmware_version is not None else self.layout


@dataclass(frozen=True, slots=True)
class RoboclawFound:
    port: str
    address: int
    version: str


def _canopen_device(c: CanopenIdentity) -> dict[str, Any]:
    return {"node_id": c.node_id, "device_type": c.device_type, "vendor_id": c.vendor_id,
            "product_code": c.product_code, "revision": c.revision, "serial": c.serial,
            "device_name": c.device_name, "nmt_state": c.nmt_state}


def attributed_unknown(unknown: Mapping[int, int], canopen_nodes: Iterable[int]) -> dict[int, int]:
    """The unknown ids minus the frames of found CANopen nodes (their EMCY, TPDOs, SDO answers...)."""
    nodes = set(canopen_nodes)
    return {can_id: n for can_id, n in unknown.items()
            if not (can_id <= 0x7FF and can_id & 0x7F in nodes and can_id & 0x780 in _CANOPEN_DEVICE_SERVICES)}


def _node_frames(node_id: int, unknown: Mapping[int, int]) -> int:
    """The frames heard on the ids a CANopen node sends on (EMCY, TPDOs, SDO answers)."""
    return sum(n for can_id, n in unknown.items() if can_id <= 0x7FF and can_id & 0x7F == node_id
               and can_id & 0x780 in _CANOPEN_DEVICE_SERVICES)


def devices(odrives: Sequence[OdriveFound], canopen: Sequence[CanopenIdentity], roboclaws: Sequence[RoboclawFound],
            unknown: Mapping[int, int], heartbeats: Mapping[int, int] | None = None) -> list[dict[str, Any]]:
    """The device list of the JSON document, ODrives, CANopen, RoboClaws then unknown ids, each by id.

    A CANopen node of another profile than CiA 402 (or whose device type is unread) is "unknown"
    with `can_id` its heartbeat id (0x700 + n) when heard, else its SDO answer id (0x580 + n),
    `frames` what was heard from it (`heartbeats`: node -> heartbeats and boot-ups), and its identity.
    """
    beats = heartbeats or {}
    out: list[dict[str, Any]] = []
    for o in sorted(odrives, key=lambda o: o.node_id):
        out.append({"kind": "odrive", "node_id": o.node_id, "firmware": o.firmware, "hardware": o.hardware,
                    "axis_state": o.axis_state, "error": o.error, "bus_voltage_v": o.bus_voltage_v})
    for c in sorted(canopen, key=lambda c: c.node_id):
        if c.is_cia402:
            out.append({"kind": "cia402", **_canopen_device(c)})
        else:
            can_id = (0x700 if c.nmt_state is not None else 0x580) + c.node_id
            frames = beats.get(c.node_id, 0) + _node_frames(c.node_id, unknown)
            out.append({"kind": "unknown", "can_id": can_id, "frames": frames, "canopen": _canopen_device(c)})
    for r in sorted(roboclaws, key=lambda r: (r.port, r.address)):
        out.append({"kind": "roboclaw", "port": r.port, "address": r.address, "version": r.version})
    for can_id in sorted(attributed_unknown(unknown, (c.node_id for c in canopen))):
        out.append({"kind": "unknown", "can_id": can_id, "frames": unknown[can_id]})
    return out


def emcy_warnings(emcy_frames: Mapping[int, int], emcy_last: Mapping[int, bytes],
                  canopen_nodes: Iterable[int]) -> list[str]:
    """One warning per found CANopen node that sent EMCY during the listen: its last error code (u16),
    error register (u8) and vendor bytes; an error code 0x0000 is an error reset (the fault cleared).
    EMCY-looking frames of nodes that are no CANopen node found are not theirs to report."""
    out = []
    for node in sorted(set(canopen_nodes) & set(emcy_frames)):
        data = emcy_last.get(node, b"")
        if len(data) != 8:
            continue
        code = int.from_bytes(data[0:2], "little")
        what = "error reset (no error now)" if code == 0 else f"error code 0x{code:04X}, error register 0x{data[2]:02X}"
        out.append(f"CANopen node {node}: {emcy_frames[node]} EMCY frame(s) heard, the last: {what}, "
                   f"vendor bytes {data[3:].hex()}")
    return out


def no_voltage_warning(odrive: OdriveFound, interface: object) -> str:
    """An ODrive asked Get_Bus_Voltage_Current that did not answer, with the likely cause."""
    text = f"ODrive node {odrive.node_id}: no answer to Get_Bus_Voltage_Current"
    if odrive.layout == "0.5" and interface == "socketcand":
        text += (" (python-can's socketcand interface sends remote frames as empty data frames, which "
                 "firmware 0.5.2-0.5.4 and the emulated 0.5 axis ignore: scan on the adapter itself)")
    return text


def _hex(value: Any, width: int = 8) -> str:
    return "-" if value is None else f"0x{int(value):0{width}X}"


def _row(d: Mapping[str, Any]) -> tuple[str, str, str]:
    kind = d["kind"]
    if kind == "odrive":
        volts = "bus ? V" if d["bus_voltage_v"] is None else f"bus {d['bus_voltage_v']:.1f} V"
        hw = f", {d['hardware']}" if d["hardware"] else ""
        return ("odrive", f"node {d['node_id']}",
                f"firmware {d['firmware']}{hw}, {d['axis_state']}, error 0x{d['error']:08X}, {volts}")
    if kind == "cia402":
        name = d["device_name"] or "(no name)"
        return ("cia402", f"node {d['node_id']}",
                f"{name}, device type {_hex(d['device_type'])}, vendor {_hex(d['vendor_id'])}, "
                f"product {_hex(d['product_code'])}, revision {_hex(d['revision'])}, serial {_hex(d['serial'])}"
                + (f", {d['nmt_state']}" if d["nmt_state"] else ""))
    if kind == "roboclaw":
        return ("roboclaw", f"{d['port']} 0x{d['address']:02X}", d["version"])
    if "canopen" in d:
        c = d["canopen"]
        state = f", {c['nmt_state']}" if c["nmt_state"] else ""
        what = ("device type not read (see `not sent`)" if c["device_type"] is None
                else f"device type {_hex(c['device_type'])}: not a CiA 402 drive")
        return ("unknown", f"CANopen node {c['node_id']}", what + state)
    return ("unknown", f"id 0x{d['can_id']:03X}", f"{d['frames']} frames")


def table(devs: Sequence[Mapping[str, Any]], warnings: Sequence[str], skipped: Sequence[str]) -> str:
    """The text a person reads: one line per device, then warnings, skipped requests, or the hints."""
    lines = []
    if devs:
        rows = [_row(d) for d in devs]
        w0 = max(len(r[0]) for r in rows)
        w1 = max(len(r[1]) for r in rows)
        lines += [f"{r[0]:<{w0}}  {r[1]:<{w1}}  {r[2]}" for r in rows]
    else:
        lines += list(NOTHING_FOUND_HINTS)
    lines += [f"warning: {w}" for w in warnings]
    lines += [f"not sent: {s}" for s in skipped]
    return "\n".join(lines)


def document(devs: list[dict[str, Any]], warnings: Sequence[str], skipped: Sequence[str]) -> dict[str, Any]:
    """The --json document."""
    doc: dict[str, Any] = {"devices": devs, "warnings": list(warnings), "skipped": list(skipped)}
    if not devs:
        doc["hints"] = list(NOTHING_FOUND_HINTS)
    return doc
