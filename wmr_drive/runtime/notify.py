"""sd_notify(3) for the service manager, written from scratch (no libsystemd, no dependency).

The protocol is one unix datagram per message, "KEY=value" lines, sent to the socket named by
$NOTIFY_SOCKET (a path, or "@name" for the abstract namespace). Without $NOTIFY_SOCKET (run by
hand, in tests) a `Notifier` is disabled and every call returns at once.

The watchdog (WatchdogSec= in the unit) is fed by `WatchdogFeeder`, a background thread that
sends WATCHDOG=1 only while the caller's `is_healthy()` says the control loop is alive: a stuck
loop then stops the pings and systemd kills and restarts the daemon.
"""

from __future__ import annotations

import os
import socket
import threading
from collections.abc import Callable, Mapping

__all__ = ["Notifier", "WatchdogFeeder", "counter_advanced"]


class Notifier:
    """Sends sd_notify messages; never raises into the caller (failed sends are counted).

    `env` defaults to `os.environ` and `pid` to `os.getpid()` (tests pass their own). The
    environment is read once, at construction.
    """

    def __init__(self, env: Mapping[str, str] | None = None, pid: int | None = None) -> None:
        environ = os.environ if env is None else env
        self._address = _socket_address(environ.get("NOTIFY_SOCKET", ""))
        self._sock: socket.socket | None = None
        self._lock = threading.Lock()
        self.sent = 0  # datagrams delivered to the socket
        self.send_failures = 0  # datagrams the kernel refused (socket gone, queue full, ...)
        self.last_error: str | None = None
        if self._address is not None:
            try:
                # Non-blocking: a full queue at the manager must not stall the caller (the
                # watchdog thread, the control thread at shutdown); it counts as a failure.
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
                self._sock.setblocking(False)
            except OSError as exc:
                self._address = None
                self.send_failures += 1
                self.last_error = f"socket: {exc}"
        self._watchdog_interval_s = (
            _watchdog_interval_s(environ, os.getpid() if pid is None else pid) if self.enabled else None
        )

    @property
    def enabled(self) -> bool:
        """True when a service manager listens ($NOTIFY_SOCKET set and usable)."""
        return self._sock is not None

    @property
    def watchdog_interval_s(self) -> float | None:
        """How often to send WATCHDOG=1, in seconds: half of $WATCHDOG_USEC (as sd_watchdog_enabled
        advises), or None when no watchdog is asked for us (not set, not ours by $WATCHDOG_PID,
        or notifications disabled)."""
        return self._watchdog_interval_s

    def send(self, message: str) -> bool:
        """Send one raw message ("KEY=value" lines); True if the kernel took it."""
        sock = self._sock
        if sock is None or self._address is None:
            return False
        try:
            sock.sendto(message.encode("utf-8", "replace"), self._address)
        except OSError as exc:
            with self._lock:
                self.send_failures += 1
                self.last_error = f"sendto: {exc}"
            return False
        with self._lock:
            self.sent += 1
        return True

    def ready(self) -> bool:
        """Start-up is complete (Type=notify: the unit becomes active, the watchdog is armed)."""
        return self.send("READY=1")

    def status(self, text: str) -> bool:
        """A one-line status shown by `systemctl status` (newlines would start a new KEY=)."""
        return self.send("STATUS=" + " ".join(text.splitlines()))

    def watchdog(self) -> bool:
        """Keep-alive ping: resets the service's WatchdogSec= timer."""
        return self.send("WATCHDOG=1")

    def stopping(self) -> bool:
        """Shutdown has begun (the unit shows "deactivating" while the wheels are brought to rest)."""
        return self.send("STOPPING=1")

    def close(self) -> None:
        """Close the socket; later calls are silent no-ops."""
        sock, self._sock = self._sock, None
        if sock is not None:
            sock.close()

    def __enter__(self) -> Notifier:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


def _socket_address(value: str) -> str | bytes | None:
    """$NOTIFY_SOCKET as a sendto() address: "/path" as is, "@name" as b"\\0name" (abstract)."""
    if value.startswith("/"):
        return value
    if value.startswith("@") and len(value) > 1:
        return b"\0" + value[1:].encode()
    return None  # unset, empty, or a form we do not speak (e.g. vsock:): stay silent


def _watchdog_interval_s(environ: Mapping[str, str], pid: int) -> float | None:
    """Half of $WATCHDOG_USEC in seconds, if the watchdog is meant for process `pid`."""
    watchdog_pid = environ.get("WATCHDOG_PID")
    if watchdog_pid is not None:
        try:
            if int(watchdog_pid) != pid:
                return None  # inherited from a parent: the watchdog is someone else's
        except ValueError:
            return None
    try:
        watchdog_usec = int(environ.get("WATCHDOG_USEC", ""))
    except ValueError:
        return None
    if watchdog_usec <= 0:
        return None
    return watchdog_usec / 2.0 / 1e6


def counter_advanced(read_counter: Callable[[], int]) -> Callable[[], bool]:
    """An `is_healthy` for `WatchdogFeeder`: True when `read_counter()` changed since the last call.

    With a loop's cycle counter this says "at least one cycle completed in the last feeder
    interval". The first call compares against the value at creation.
    """
    last = [read_counter()]

    def is_healthy() -> bool:
        now = read_counter()
        advanced = now != last[0]
        last[0] = now
        return advanced

    return is_healthy


class WatchdogFeeder:
    """A daemon thread sending WATCHDOG=1 every `interval_s` while `is_healthy()` is True.

    `interval_s` defaults to `notifier.watchdog_interval_s`; when that is None (no watchdog
    configured, or not under systemd) `start()` does nothing. `is_healthy` runs on the feeder
    thread; if it raises, that counts as unhealthy (no ping).
    """

    def __init__(
        self,
        notifier: Notifier,
        is_healthy: Callable[[], bool],
        interval_s: float | None = None,
    ) -> None:
        self._notifier = notifier
        self._is_healthy = is_healthy
        self.interval_s = notifier.watchdog_interval_s if interval_s is None else interval_s
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.pings_sent = 0  # WATCHDOG=1 handed to the notifier
        self.pings_withheld = 0  # intervals where is_healthy() said no (or raised)

    @property
    def running(self) -> bool:
        """True while the feeder thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> bool:
        """Start the thread; False (and nothing started) without a watchdog interval or socket."""
        if self.running:
            return True
        if self.interval_s is None or self.interval_s <= 0 or not self._notifier.enabled:
            return False
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="wmr-watchdog", daemon=True)
        self._thread.start()
        return True

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop the thread and wait up to `timeout_s` seconds for it."""
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join(timeout_s)

    def _run(self) -> None:
        assert self.interval_s is not None
        # Event.wait paces the pings and wakes at once on stop(); wait first, so the first
        # ping follows one interval of evidence that the loop is alive.
        while not self._stop.wait(self.interval_s):
            try:
                healthy = bool(self._is_healthy())
            except Exception:
                healthy = False
            if healthy:
                self._notifier.watchdog()
                self.pings_sent += 1
            else:
                self.pings_withheld += 1

    def __enter__(self) -> WatchdogFeeder:
        self.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop()
