"""How a CAN backend rebuilds its bus after a loss: the factory `CanPort` calls, and the link's name.

The factory re-runs `can.Bus(**bus)` with the configured section. For socketcand it first checks
that the gateway accepts a TCP connection at all (0.5 s at most): python-can's own connect
retries a refused connection for 10 s in a busy loop, which would burn a core on the helper
thread for as long as the gateway is away. A socketcand link that stops forwarding frames for
`SOCKETCAND_SILENCE_S` also counts as lost: a TCP gateway can vanish without any error reaching
us (a dead link that raises no exception; docs/drives.md §7).
"""

from __future__ import annotations

import socket
from collections.abc import Callable, Mapping
from typing import Any, Final

import can

__all__ = ["SOCKETCAND_SILENCE_S", "link_name", "rebuild_plan"]

SOCKETCAND_SILENCE_S: Final = 1.0  # no frame from a socketcand gateway for this long: link lost [s]
_PROBE_TIMEOUT_S: Final = 0.5


def link_name(bus: Mapping[str, Any]) -> str:
    """e.g. "CAN socketcand can0@127.0.0.1:29536", "CAN socketcan can0"."""
    interface = bus.get("interface", "?")
    channel = bus.get("channel", "")
    where = f"@{bus['host']}:{bus['port']}" if interface == "socketcand" and "host" in bus else ""
    return f"CAN {interface} {channel}{where}".rstrip()


def rebuild_plan(bus: Mapping[str, Any]) -> tuple[Callable[[], can.BusABC], float | None]:
    """(the factory that builds a fresh bus from the `bus` section, the silence timeout [s] or None)."""
    kwargs = dict(bus)
    if kwargs.get("interface") != "socketcand":
        return (lambda: can.Bus(**kwargs)), None
    host, port = str(kwargs.get("host", "127.0.0.1")), int(kwargs.get("port", 29536))

    def build_socketcand() -> can.BusABC:
        # Refused or unreachable: fail now (OSError), not after python-can's 10 s busy retry loop.
        with socket.create_connection((host, port), timeout=_PROBE_TIMEOUT_S):
            pass
        return can.Bus(**kwargs)

    return build_socketcand, SOCKETCAND_SILENCE_S
