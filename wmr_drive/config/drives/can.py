"""Config rules shared by the CAN drive types (odrive, cia402): one bus, distinct node ids."""

from __future__ import annotations

from collections.abc import Mapping


def check_can_pair(right_node_id: int, left_node_id: int, bus: Mapping[str, object]) -> None:
    """Both wheels on one CAN bus: distinct node ids, and a `bus` section python-can can open."""
    if right_node_id == left_node_id:
        raise ValueError(f"drives.left.node_id: must differ from drives.right.node_id ({right_node_id})")
    if "interface" not in bus:
        raise ValueError("bus.interface: expected a python-can interface name such as socketcan")
    if bus.get("interface") == "udp_multicast":
        raise ValueError("bus.interface: udp_multicast is not supported (it floods the LAN)")
