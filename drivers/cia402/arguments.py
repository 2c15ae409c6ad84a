"""Checks of a CiA 402 drive's settings, before anything is sent (the errors name the wheel)."""

from __future__ import annotations

from drivers.cia402.bring_up import MODE_CODES
from drivers.common import WheelScaling

__all__ = ["check_arguments"]


def check_arguments(name: str, node_id: int, mode: str, counts_per_rev: int, gear_ratio: float, direction: int,
                     heartbeat_ms: int, master_node_id: int) -> WheelScaling:
    """ValueError for the first bad argument; the counts <-> wheel rad scaling otherwise."""
    if not 1 <= node_id <= 127 or node_id == master_node_id:
        raise ValueError(f"{name}: CiA 402 node id must be 1..127 and not {master_node_id} "
                         f"(the daemon's heartbeat id), got {node_id}")
    if mode not in MODE_CODES:
        raise ValueError(f"{name}: mode must be one of {sorted(MODE_CODES)}, got {mode!r}")
    # counts per wheel rad is 1 / wheel rad per count (the order this driver has always used)
    scaling = WheelScaling(name, gear_ratio, direction, counts_per_rev=counts_per_rev, reciprocal="to_motor")
    if not 1 <= heartbeat_ms <= 0xFFFF:
        raise ValueError(f"{name}: heartbeat_ms must be 1..65535, got {heartbeat_ms}")
    return scaling
