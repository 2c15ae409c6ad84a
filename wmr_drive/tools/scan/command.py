"""`wmr-drive scan [--config FILE | --bus YAML] [--serial PORT]... [--listen-s S] [--json] [--write-config OUT.yaml]`.

What is on the bus, without changing anything: listen, then read-only requests (can_scan), and
RoboClaw Read Version on each serial port (roboclaw_scan). Exit 0 when the scan ran (also with
nothing found: then the hints say what to check), 2 on bad arguments, 3 when a bus or port cannot
be opened (named on stderr).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import can
import yaml

from wmr_drive.backends.can_links import rebuild_plan
from wmr_drive.tools.scan import plan
from wmr_drive.tools.scan.can_scan import DEFAULT_ANSWER_WAIT_S, CanScanResult, ScanBusError, scan_can
from wmr_drive.tools.scan.report import (
    RoboclawFound,
    devices,
    document,
    emcy_warnings,
    no_voltage_warning,
    table,
)
from wmr_drive.tools.scan.roboclaw_scan import DEFAULT_BAUDRATES, ScanPortError, scan_roboclaw
from wmr_drive.tools.scan.skeleton import skeleton

EXIT_ARGS = 2
EXIT_OPEN = 3


class _ArgError(Exception):
    pass


def add_arguments(parser: argparse.ArgumentParser) -> None:
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--config", help="a robot config: its `bus` section (and its RoboClaw ports) is scanned")
    where.add_argument("--bus", help="a bus section as inline YAML, e.g. '{interface: socketcan, channel: can0}'")
    parser.add_argument("--serial", action="append", default=[], metavar="PORT",
                        help="a RoboClaw serial port (/dev/serial/by-id/...); repeatable")
    parser.add_argument("--listen-s", type=float, default=1.0, help="listen this long before asking [s] (default 1)")
    parser.add_argument("--answer-wait-s", type=float, default=DEFAULT_ANSWER_WAIT_S,
                        help=f"wait this long for each round of answers [s] (default {DEFAULT_ANSWER_WAIT_S})")
    parser.add_argument("--min-bus-voltage-v", type=float, default=plan.LOW_BUS_VOLTAGE_V,
                        help=f"warn when an ODrive's bus voltage is below this [V] (default {plan.LOW_BUS_VOLTAGE_V})"
                        )
    parser.add_argument("--json", action="store_true", help='print {"devices": [...]} as JSON')
    parser.add_argument("--write-config", metavar="OUT.yaml",
                        help="write a config skeleton for the one pair of drives found")
    parser.add_argument("--can-log", metavar="FILE", help="log every CAN frame sent and received (python-can format "
                        "by extension: .asc, .blf, .log, .csv); sent frames are Tx")


def _mapping(text: str, what: str) -> dict[str, Any]:
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise _ArgError(f"{what}: not valid YAML: {exc}") from None
    if not isinstance(value, dict):
        raise _ArgError(f"{what}: expected a mapping")
    return value


def _targets(args: argparse.Namespace) -> tuple[dict[str, Any] | None, str, list[str], int | None]:
    """(the bus section or None, where it came from, the serial ports, a configured RoboClaw baud rate)."""
    ports, baud = list(args.serial), None
    if args.bus is not None:
        bus = _mapping(args.bus, "--bus")
        if "interface" not in bus:
            raise _ArgError("--bus: expected a bus section with `interface` (and `channel`), e.g. "
                            "'{interface: socketcan, channel: can0}'")
        return bus, "--bus", ports, baud
    if args.config is None:
        if not ports:
            raise _ArgError("nothing to scan: give --config FILE, --bus YAML or --serial PORT")
        return None, "", ports, baud
    try:
        doc = _mapping(Path(args.config).read_text(encoding="utf-8"), args.config)
    except OSError as exc:
        raise _ArgError(f"--config {args.config}: {exc}") from None
    drives = doc.get("drives") or {}
    for wheel in ("right", "left"):
        d = drives.get(wheel) if isinstance(drives, dict) else None
        if isinstance(d, dict) and d.get("type") == "roboclaw" and d.get("port"):
            if d["port"] not in ports:
                ports.append(str(d["port"]))
            baud = int(d.get("baudrate", 115200))
    section = doc.get("bus")
    if section is not None and not isinstance(section, dict):
        raise _ArgError(f"{args.config}: bus: expected a mapping (the keyword arguments of can.Bus)")
    if section is None and not ports:
        raise _ArgError(f"{args.config}: bus: no bus section and no RoboClaw port to scan")
    return section, f"{args.config}: bus", ports, baud


def _check_numbers(args: argparse.Namespace) -> None:
    for name in ("listen_s", "answer_wait_s"):
        value = getattr(args, name)
        if not value > 0.0:
            raise _ArgError(f"--{name.replace('_', '-')}: expected seconds > 0, got {value}")


def _scan_bus(bus: dict[str, Any], source: str, args: argparse.Namespace) -> CanScanResult:
    if bus.get("interface") == "socketcand":  # refused at once, not after python-can's 10 s retry loop
        try:
            rebuild_plan(bus)[0]().shutdown()
        except (OSError, can.CanError) as exc:
            raise ScanBusError(f"{source}: cannot open CAN bus {bus}: {exc}") from None
    logger = None
    if args.can_log:
        try:
            logger = can.Logger(args.can_log)
        except (ValueError, OSError) as exc:
            raise _ArgError(f"--can-log {args.can_log}: {exc}") from None
    try:
        return scan_can(bus, source=source, listen_s=args.listen_s, answer_wait_s=args.answer_wait_s,
                        frame_log=logger)
    finally:
        if logger is not None:
            logger.stop()


def run(args: argparse.Namespace) -> int:
    try:
        _check_numbers(args)
        bus, source, ports, baud = _targets(args)
    except _ArgError as exc:
        print(f"wmr-drive scan: {exc}", file=sys.stderr)
        return EXIT_ARGS
    warnings: list[str] = []
    try:
        can_result = _scan_bus(bus, source, args) if bus is not None else None
        roboclaws: list[RoboclawFound] = []
        bauds = [baud, *(b for b in DEFAULT_BAUDRATES if b != baud)] if baud else list(DEFAULT_BAUDRATES)
        found_baud = None
        for port in ports:
            found, at = scan_roboclaw(port, bauds)
            roboclaws += found
            found_baud = found_baud or at
            if not found:
                warnings.append(f"{port}: no RoboClaw answered Read Version at 0x80-0x87 at {bauds} baud")
    except _ArgError as exc:
        print(f"wmr-drive scan: {exc}", file=sys.stderr)
        return EXIT_ARGS
    except (ScanBusError, ScanPortError) as exc:
        print(f"wmr-drive scan: {exc}", file=sys.stderr)
        return EXIT_OPEN
    return _report(args, can_result, roboclaws, bus, found_baud, warnings)


def _report(args: argparse.Namespace, can_result: CanScanResult | None, roboclaws: list[RoboclawFound],
            bus: dict[str, Any] | None, baud: int | None, warnings: list[str]) -> int:
    odrives = can_result.odrives if can_result else []
    canopen = can_result.canopen if can_result else []
    unknown = can_result.listen.unknown if can_result else {}
    skipped = can_result.skipped if can_result else []
    beats = {n: c.heartbeats + c.boot_ups for n, c in can_result.listen.canopen.items()} if can_result else {}
    devs = devices(odrives, canopen, roboclaws, unknown, beats)
    if can_result:
        warnings += emcy_warnings(can_result.listen.emcy_candidates, can_result.listen.emcy_last,
                                  (c.node_id for c in canopen))
    warnings += [w for o in odrives if (w := plan.bus_voltage_warning(o.node_id, o.bus_voltage_v,
                                                                        args.min_bus_voltage_v)) is not None]
    asked = can_result.voltage_asked if can_result else set()
    interface = bus.get("interface") if bus else None
    warnings += [no_voltage_warning(o, interface) for o in odrives if o.bus_voltage_v is None and o.node_id in asked]
    if args.write_config:
        text, what = skeleton(devs, bus, baud or 115200)
        if text is None:
            warnings.append(f"--write-config {args.write_config}: not written: {what}")
        else:
            try:
                Path(args.write_config).write_text(text, encoding="utf-8")
            except OSError as exc:
                print(f"wmr-drive scan: --write-config {args.write_config}: {exc}", file=sys.stderr)
                return EXIT_ARGS
            print(f"wrote {args.write_config}: {what}", file=sys.stderr)
    if args.json:
        print(json.dumps(document(devs, warnings, skipped), indent=2))
    else:
        print(table(devs, warnings, skipped))
    return 0
