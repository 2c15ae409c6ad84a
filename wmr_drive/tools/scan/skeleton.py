"""`scan --write-config`: a config skeleton for the one pair of drives found (pure: text out).

Exactly one pair of drives of one kind: two ODrive axes, two CiA 402 drives, or one RoboClaw
(its channels M1 and M2). The ids come from the scan; which drive is right, which way is
forward, the gear ratio and the geometry are not known from a scan: the text marks them to be
measured or checked (`wmr-drive commission` finds swapped and reversed drives).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

_HEADER = """\
# Written by `wmr-drive scan --write-config` from what answered on the bus. Before anything moves:
# measure the geometry (TO MEASURE), check the drive settings (TO CHECK), run `wmr-drive check-config`
# on this file, then `wmr-drive commission` (on blocks) to find a swapped pair or a reversed wheel.

robot:
  id: robot1
  wheel_radius_m: 0.11          # TO MEASURE: the wheel's radius at the tyre's contact [m]
  track_half_width_m: 0.32      # TO MEASURE: half the distance between the wheel contact points [m]

limits:                         # low for the first runs; raise once commissioned
  wheel_speed_rad_s: 10.0
  wheel_accel_rad_s2: 50.0
  linear_speed_m_s: 0.5
  angular_speed_rad_s: 1.5
  linear_accel_m_s2: 0.3

"""


def _flow(value: Any) -> str:
    """A YAML flow value (JSON is YAML) for a scalar or a small mapping."""
    return json.dumps(value)


def _bus(bus: Mapping[str, Any]) -> str:
    lines = ["bus:                            # the bus the scan ran on"]
    lines += [f"  {key}: {_flow(value)}" for key, value in bus.items()]
    return "\n".join(lines) + "\n\n"


def _line(text: str, comment: str | None = None) -> str:
    """One YAML line, its comment at column 32 as in config/*.yaml (a device's text on one line)."""
    return text if comment is None else f"{text:<31} # {' '.join(comment.split())}"


def _found(d: Mapping[str, Any]) -> str:
    """What the scan found of a drive, for a comment."""
    if d["kind"] == "odrive":
        hw = f", {d['hardware']}" if d.get("hardware") else ""
        return f"found: ODrive, firmware {d.get('firmware')}{hw}"
    ident = [f"{name} 0x{d[key]:08X}" for key, name in (("vendor_id", "vendor"), ("product_code", "product"),
                                                          ("revision", "revision")) if d.get(key) is not None]
    return "found: " + ", ".join([str(d.get("device_name") or "CiA 402 drive"), *ident])


def _odrive(drives: Sequence[Mapping[str, Any]]) -> str:
    out = ["drives:"]
    for wheel, d, direction in zip(("right", "left"), drives, (1, -1), strict=True):
        firmware = "0.6" if str(d.get("firmware")).startswith("0.6") else "0.5"
        out += [f"  {wheel}:", _line("    type: odrive", _found(d)),
                _line(f"    node_id: {d['node_id']}", "TO CHECK: which wheel it turns (commission)"),
                _line("    gear_ratio: 1.0", "TO MEASURE: motor turns per wheel turn"),
                _line(f"    direction: {direction}", "TO CHECK: +1 when positive motor turns drive forward"),
                _line(f"    firmware: {_flow(firmware)}", "as the scan found it")]
    return "\n".join(out) + "\n"


def _cia402(drives: Sequence[Mapping[str, Any]]) -> str:
    out = ["drives:"]
    for wheel, d, direction in zip(("right", "left"), drives, (1, -1), strict=True):
        out += [f"  {wheel}:", _line("    type: cia402", _found(d)),
                _line(f"    node_id: {d['node_id']}", "TO CHECK: which wheel it turns (commission)"),
                _line("    # eds: /etc/wmr-drive/drive.eds", "TO CHECK: the vendor's EDS (default: the generic one)"),
                "    mode: csv",
                _line("    counts_per_rev: 4096", "TO CHECK: position units per motor turn"),
                _line("    gear_ratio: 1.0", "TO MEASURE: motor turns per wheel turn"),
                _line(f"    direction: {direction}", "TO CHECK: +1 when positive motor turns drive forward")]
    return "\n".join(out) + "\n"


def _roboclaw(r: Mapping[str, Any], baudrate: int) -> str:
    out = ["drives:"]
    for wheel, channel, direction in (("right", "M1", 1), ("left", "M2", -1)):
        out += [f"  {wheel}:", _line("    type: roboclaw", f"found: {r.get('version', 'RoboClaw')}"),
                f"    port: {_flow(r['port'])}", f"    baudrate: {baudrate}", f"    address: 0x{r['address']:02X}",
                _line(f"    channel: {channel}", "TO CHECK: which wheel it turns (commission)"),
                _line("    counts_per_rev: 4096", "TO CHECK: quadrature counts per motor turn"),
                _line("    gear_ratio: 1.0", "TO MEASURE: motor turns per wheel turn"),
                _line(f"    direction: {direction}", "TO CHECK: +1 when positive counts drive forward")]
    return "\n".join(out) + "\n"


def skeleton(devs: Sequence[Mapping[str, Any]], bus: Mapping[str, Any] | None,
             roboclaw_baudrate: int = 115200) -> tuple[str | None, str]:
    """(the YAML text, what it holds) or (None, why not) from the scan's device list."""
    drives = [d for d in devs if d["kind"] in ("odrive", "cia402", "roboclaw")]
    kinds = sorted({d["kind"] for d in drives})
    counts = ", ".join(f"{sum(d['kind'] == k for d in drives)} {k}" for k in kinds) or "no drives"
    if kinds == ["roboclaw"] and len(drives) == 1:
        r = drives[0]
        return (_HEADER + _roboclaw(r, roboclaw_baudrate),
                f"RoboClaw 0x{r['address']:02X} on {r['port']}: M1 right, M2 left")
    if len(kinds) == 1 and len(drives) == 2 and kinds[0] != "roboclaw" and bus is not None:
        pair = sorted(drives, key=lambda d: int(d["node_id"]))  # the lower node id right
        nodes = [d["node_id"] for d in pair]
        body = _odrive(pair) if kinds[0] == "odrive" else _cia402(pair)
        return _HEADER + _bus(bus) + body, f"{kinds[0]} nodes {nodes[0]} (right) and {nodes[1]} (left)"
    return None, f"needs exactly one pair of drives of one kind, found {counts}"
