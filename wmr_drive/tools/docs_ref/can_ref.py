"""The reference of the frames each drive family's driver sends and accepts (docs: reference/generated/can.md).

Generated from the drivers themselves: ODrive's CANSimple message tables (`MESSAGES_05`,
`MESSAGES_06`: the DBCs' own layout, checked against them in the tests) and the command ids the
driver names (`CMD_*` of drivers/odrive), the CiA 402 driver's COB-ids (`COB_*` of
drivers/cia402/frames.py) and PDO mappings (drivers/cia402/bring_up.py), and the RoboClaw
packet-serial commands (`CMD_*` of drivers/roboclaw/protocol.py). A constant's meaning is its
comment in the driver's source, read here, never written twice.
"""

from __future__ import annotations

import io
import re
import tokenize
from collections.abc import Mapping
from types import ModuleType

from drivers.cia402 import bring_up as cia402_bring_up
from drivers.cia402 import frames as cia402_frames
from drivers.odrive import codec05, codec06
from drivers.odrive import frames as odrive_frames
from drivers.odrive.messages import MessageSpec
from drivers.roboclaw import protocol as roboclaw_protocol
from wmr_drive.tools.docs_ref.markdown import code, table

_CONSTANT = re.compile(r"^([A-Z][A-Z0-9_]*)\s*(?::\s*Final)?\s*=")


def constants(module: ModuleType, prefix: str) -> list[tuple[str, object, str]]:
    """(name, value, trailing comment) of each module-level `PREFIX...` constant, in source order."""
    source = module.__loader__.get_source(module.__name__) if module.__loader__ else None  # type: ignore[attr-defined]
    if not source:
        raise RuntimeError(f"no source for {module.__name__}")
    comments: dict[int, str] = {}
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            comments[tok.start[0]] = tok.string.lstrip("#").strip()
    out = []
    for number, line in enumerate(source.splitlines(), start=1):
        m = _CONSTANT.match(line)
        if m and m.group(1).startswith(prefix) and hasattr(module, m.group(1)):
            out.append((m.group(1), getattr(module, m.group(1)), comments.get(number, "")))
    return out


def _signals(spec: MessageSpec) -> str:
    if not spec.signals:
        return "no payload"
    return ", ".join(f"{s.name} ({s.kind}{s.bits}{f' x{s.scale:g}' if s.scale != 1.0 else ''}"
                     f" @bit {s.start_bit})" for s in spec.signals)


def odrive_used_ids() -> set[int]:
    """The command ids the ODrive driver names (its CMD_* constants)."""
    return {int(str(v)) for m in (odrive_frames, codec05, codec06) for _, v, _ in constants(m, "CMD_")}


def _odrive_table(messages: Mapping[int, MessageSpec], used: set[int]) -> str:
    direction = {"host": "sends", "drive": "accepts", "both": "both"}
    return table(("cmd id", "message", "DLC", "wmr-drive", "signals (little-endian)"), (
        (code(f"0x{cmd:02X}"), spec.name, spec.length,
         direction[spec.sender] if cmd in used else "–", _signals(spec))
        for cmd, spec in sorted(messages.items())))


def _odrive() -> str:
    used = odrive_used_ids()
    named = table(("constant", "cmd id", "what"), (
        (code(n), code(f"0x{int(str(v)):02X}"), c) for n, v, c in constants(odrive_frames, "CMD_")))
    return (
        "## ODrive (CANSimple)\n\n"
        "Arbitration id = `node_id << 5 | cmd_id` on 11-bit ids, all values little-endian "
        "(docs/drives.md). The command ids the driver names:\n\n" + named +
        "\nEvery message of firmware 0.5.6's DBC; *wmr-drive* says whether the driver sends it (host to "
        "drive) or accepts it (drive to host), a dash where it does neither:\n\n"
        + _odrive_table(codec05.MESSAGES_05, used) +
        "\nEvery message of firmware 0.6.10's DBC:\n\n" + _odrive_table(codec06.MESSAGES_06, used))


def _cia402() -> str:
    cobs = table(("constant", "COB-id", "what"), (
        (code(n), ", ".join(code(f"0x{x:03X}") for x in v) if isinstance(v, tuple) else code(f"0x{int(str(v)):03X}"),
         c) for n, v, c in constants(cia402_frames, "COB_")))
    bits = cia402_bring_up._BITS
    pdos = table(("PDO", "mapped objects (index:sub, bits)"), (
        (name, ", ".join(f"0x{i:04X}:{s} ({bits[t]} bit)" for i, s, t in entries))
        for name, entries in (("RPDO1 (sent)", cia402_bring_up._RPDO1), ("TPDO1 (accepted)", cia402_bring_up._TPDO1),
                              ("TPDO2 (accepted)", cia402_bring_up._TPDO2))))
    nmt = table(("constant", "value", "what"), (
        (code(n), code(f"0x{int(str(v)):02X}"), c) for n, v, c in constants(cia402_frames, "NMT_")))
    return ("## CiA 402 (CANopen)\n\nThe COB-ids of the predefined connection set that the driver uses "
            "(a node's id is added where noted):\n\n" + cobs +
            "\nThe PDOs the bring-up maps (the others are switched off):\n\n" + pdos +
            "\nNMT commands and states:\n\n" + nmt)


def _roboclaw() -> str:
    cmds = table(("constant", "command", "what"), (
        (code(n), v, c) for n, v, c in constants(roboclaw_protocol, "CMD_")))
    return ("## RoboClaw (packet serial)\n\nNot CAN: packets on a serial port (address, command, data, "
            "CRC16). The commands the driver sends:\n\n" + cmds)


def render() -> str:
    return ("# Frames per drive family\n\nWhat each driver sends and accepts, generated from the drivers' "
            "own tables and constants when the documentation is built (the protocol facts behind them: "
            "docs/drives.md).\n\n" + _odrive() + "\n" + _cia402() + "\n" + _roboclaw())
