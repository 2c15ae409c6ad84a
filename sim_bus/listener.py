"""The hub's listening socket, which can be taken down for a while and comes back on the same port.

`< wmrsim drop SECONDS >` (sim_bus.hub) models a gateway that goes away (a socketcand server
restarted, a Wi-Fi bridge that drops out): every client connection is closed, connection
attempts are refused for SECONDS, then the hub listens again on the same port, as the same
server would after a restart.
"""

from __future__ import annotations

import contextlib
import math
import select
import socket
import threading
import time

__all__ = ["Listener"]


class Listener:
    """A TCP server socket bound at construction (so `port` is known), with a drop-for-a-while switch."""

    def __init__(self, host: str, port: int) -> None:
        self._sock: socket.socket | None = socket.create_server((host, port))
        self.host, self.port = self._sock.getsockname()[:2]
        self._down_until_s = 0.0
        self._drop_request_s: float | None = None
        self._lock = threading.Lock()
        self.drops = 0

    @property
    def down(self) -> bool:
        """True while dropped: connections are refused."""
        return self._sock is None

    def request_drop(self, duration_s: float) -> None:
        """Ask the accepting thread to drop every client and refuse connections for duration_s [s].

        Raises ValueError unless 0 < duration_s <= 3600. The drop happens at that thread's next
        pass (within its poll interval), so the client that asked still gets its reply.
        """
        if not (math.isfinite(duration_s) and 0.0 < duration_s <= 3600.0):
            raise ValueError(f"drop: expected seconds in (0, 3600], got {duration_s!r}")
        with self._lock:
            self._drop_request_s = duration_s

    def take_drop(self) -> float | None:
        """The drop duration asked for since the last call [s], or None; the caller drops its clients."""
        with self._lock:
            duration_s, self._drop_request_s = self._drop_request_s, None
        if duration_s is not None:
            self._close()
            self._down_until_s = time.monotonic() + duration_s
            self.drops += 1
        return duration_s

    def accept(self, timeout_s: float) -> tuple[socket.socket, object] | None:
        """A new connection, or None after at most timeout_s [s] (also while dropped)."""
        sock = self._sock
        if sock is None:
            if time.monotonic() < self._down_until_s:
                time.sleep(timeout_s)
                return None
            try:
                sock = self._sock = socket.create_server((self.host, self.port))
            except OSError:  # the port is not free yet: try again at the next pass
                time.sleep(timeout_s)
                return None
        ready, _, _ = select.select([sock], [], [], timeout_s)
        if not ready:
            return None
        return sock.accept()

    def close(self) -> None:
        self._close()
        self._down_until_s = math.inf  # never listens again

    def _close(self) -> None:
        sock, self._sock = self._sock, None
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.close()
