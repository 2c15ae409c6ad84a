"""A TCP hub speaking the socketcand protocol, bridging clients to an in-process virtual CAN bus.

Any program reaches the simulated robot with python-can's stock client::

    bus = can.Bus(interface="socketcand", host="127.0.0.1", port=hub.port, channel="can0")

Each TCP client in raw mode is bridged to its own python-can `virtual` bus on the hub's
internal channel, which the SimRobot's bus shares: a frame from one client reaches every other
client and the emulated devices, and device frames reach every client (a client does not get
its own frames back, as with a CAN_RAW socket). The fan-out is the virtual bus's own.

Protocol (socketcand raw mode, the subset python-can 4.x uses; ``<`` and ``>`` delimit messages):
    server: ``< hi >`` on connect
    client: ``< open CHANNEL >``  → ``< ok >`` (CHANNEL must equal `bus_name`, any if None)
    client: ``< rawmode >``       → ``< ok >``; then frames flow both ways:
    server: ``< frame ID SECS.USECS DATA >``  ID 3 hex digits (11-bit) or 8 (29-bit), DATA the
            payload bytes as one run of hex digits (empty payload: two spaces, as socketcand)
    client: ``< send ID LEN B0 B1 ... >``    LEN and each byte in hex, bytes unpadded ("0", "ff")
    client: ``< echo >``          → ``< echo >``
Frames reach the client only ~0.1 s after its rawmode ``< ok >`` (queued meanwhile, none lost)
so that the reply and the first frame never arrive in one read of python-can's handshake.

Out-of-band extension (any state, also without open/rawmode), for run-time fault switching
from other processes (see sim_bus.faults for names and values)::

    < wmrsim fault NAME VALUE >   e.g. ``< wmrsim fault drop_fraction 0.2 >``,
                                  ``< wmrsim fault silence right,left >``, ``... silence none >``,
                                  ``< wmrsim fault bus_stopped true >``
    < wmrsim faults >             → ``< ok {"drop_fraction": 0.0, ...} >`` (JSON of the faults)
    < wmrsim clear >              removes every fault
    < wmrsim reboot WHEEL >       that wheel's emulated drive reboots now (sim_bus.faults)
    < wmrsim drop SECONDS >       every client is disconnected and connections are refused for
                                  SECONDS, then the hub listens again on the same port (sim_bus.listener)
Replies are ``< ok >`` or ``< error TEXT >``. `fault_command()` is a small client for it.

Robustness: bad input (garbage outside brackets, malformed or unknown commands, wrong lengths,
byte values > 0xFF, ids out of range, non-ASCII) is logged (rate-limited), counted and skipped;
in raw mode it gets no reply (python-can would misread an ``< error >`` as a CAN error frame).
While the faults say bus_stopped, client frames are not relayed either (the bus is quiet).
`close()` stops every thread and closes every socket and bus.
"""

from __future__ import annotations

import contextlib
import json
import logging
import select
import socket
import threading
import time
from typing import Any

import can

from sim_bus.faults import FaultInjector
from sim_bus.listener import Listener
from sim_bus.socketcand import Garbage, clean_text, format_frame, parse_send, split_messages

log = logging.getLogger(__name__)

_POLL_S = 0.05  # how often idle threads look at the stop flag
_BATCH_FRAMES = 20  # frames per sendall (~45 bytes each, stays under python-can's 1024-byte reads)


class _RateLimitedLog:
    """At most one log line per interval; says how many were suppressed."""

    def __init__(self, interval_s: float = 2.0) -> None:
        self._interval_s = interval_s
        self._last_s = -1e18
        self._suppressed = 0
        self._lock = threading.Lock()

    def warning(self, fmt: str, *args: object) -> None:
        now = time.monotonic()
        with self._lock:
            if now - self._last_s < self._interval_s:
                self._suppressed += 1
                return
            suppressed, self._suppressed, self._last_s = self._suppressed, 0, now
        suffix = f" ({suppressed} similar suppressed)" if suppressed else ""
        log.warning(fmt + suffix, *args)


class _Session:
    """One TCP client: a reader thread (socket → bus) and, in raw mode, a forwarder (bus → socket)."""

    def __init__(self, hub: Hub, sock: socket.socket, addr: Any) -> None:
        self.hub = hub
        self.sock = sock
        self.addr = addr
        self.state = "new"  # new → open → raw
        self.bus: can.BusABC | None = None
        self.stop = threading.Event()
        self._send_lock = threading.Lock()
        self._buffer = ""
        self.reader = threading.Thread(target=self._run_reader, name=f"hub-reader-{addr}", daemon=True)
        self.forwarder: threading.Thread | None = None

    def start(self) -> None:
        self.reader.start()

    def shutdown(self) -> None:
        self.stop.set()
        with contextlib.suppress(OSError):
            self.sock.shutdown(socket.SHUT_RDWR)

    def join(self, timeout_s: float) -> None:
        self.reader.join(timeout_s)
        if self.forwarder is not None:
            self.forwarder.join(timeout_s)

    # --- socket out ----------------------------------------------------------------------------
    def _write(self, text: str) -> bool:
        try:
            with self._send_lock:
                self.sock.sendall(text.encode("ascii"))
        except OSError as exc:
            if not self.stop.is_set():
                self.hub._bad.warning("hub: client %s: send failed (%s), closing", self.addr, exc)
            self.shutdown()
            return False
        return True

    # --- socket in -----------------------------------------------------------------------------
    def _run_reader(self) -> None:
        try:
            if not self._write("< hi >"):
                return
            while not self.stop.is_set():
                try:
                    ready, _, _ = select.select([self.sock], [], [], _POLL_S)
                except (OSError, ValueError):
                    break
                if not ready:
                    continue
                try:
                    chunk = self.sock.recv(4096)
                except OSError:
                    break
                if not chunk:
                    break
                self._buffer += chunk.decode("ascii", errors="replace")
                self._process_buffer()
        except Exception:  # a bug here must end this session only, never the hub
            log.exception("hub: client %s: session failed", self.addr)
        finally:
            self.shutdown()
            if self.forwarder is not None:
                self.forwarder.join()  # it sees the stop flag within _POLL_S
            elif self.bus is not None:
                self.bus.shutdown()
            with contextlib.suppress(OSError):
                self.sock.close()
            self.hub._session_ended(self)

    def _process_buffer(self) -> None:
        items, self._buffer = split_messages(self._buffer)
        for item in items:
            if isinstance(item, Garbage):
                self._bad(item.what)
            else:
                self._handle(item.tokens)

    def _bad(self, what: str) -> None:
        self.hub._count("bad_input")
        self.hub._bad.warning("hub: client %s: bad input skipped: %s", self.addr, what)

    def _reply_error(self, text: str) -> None:
        if self.state != "raw":
            self._write(f"< error {clean_text(text)} >")

    def _handle(self, tokens: list[str]) -> None:
        if not tokens:
            self._bad("empty message")
            return
        cmd, args = tokens[0], tokens[1:]
        if cmd == "send":
            if self.state != "raw":
                self._bad("send before rawmode")
                self._reply_error("send needs rawmode")
                return
            try:
                msg = parse_send(args)
            except ValueError as exc:
                self._bad(str(exc))
                return
            self.hub._relay(self, msg)
        elif cmd == "wmrsim":
            self._write(self.hub._wmrsim(args))
        elif cmd == "open" and self.state == "new" and len(args) == 1:
            if self.hub.bus_name is None or args[0] == self.hub.bus_name:
                self.state = "open"
                self._write("< ok >")
            else:
                self._bad(f"open of unknown bus {args[0]!r}")
                self._write("< error could not open bus >")
        elif cmd == "rawmode" and self.state == "open" and not args:
            self.bus = can.Bus(interface="virtual", channel=self.hub.channel)
            self.state = "raw"
            if self._write("< ok >"):
                self.forwarder = threading.Thread(
                    target=self._run_forwarder, name=f"hub-forwarder-{self.addr}", daemon=True
                )
                self.forwarder.start()
        elif cmd == "echo" and not args:
            self._write("< echo >")
        else:
            self.hub._count("unknown_commands")
            self._bad(f"unknown or misplaced command {' '.join(tokens)[:60]!r}")
            self._reply_error("unknown command")

    # --- bus → socket ----------------------------------------------------------------------------
    def _run_forwarder(self) -> None:
        bus = self.bus
        assert bus is not None
        try:
            # Let python-can's handshake read of "< ok >" complete before any frame follows.
            self.stop.wait(self.hub.raw_start_delay_s)
            while not self.stop.is_set():
                msg = bus.recv(_POLL_S)
                if msg is None:
                    continue
                lines: list[str] = []
                while msg is not None:
                    if msg.is_error_frame or msg.is_remote_frame or len(msg.data) > 8:
                        self.hub._count("frames_not_forwarded")
                    else:
                        lines.append(format_frame(msg))
                    if len(lines) >= _BATCH_FRAMES:
                        break
                    msg = bus.recv(0)
                if lines:
                    if not self._write("".join(lines)):
                        break
                    self.hub._count("frames_to_clients", len(lines))
        except Exception:
            log.exception("hub: client %s: forwarder failed", self.addr)
            self.shutdown()
        finally:
            bus.shutdown()


class Hub:
    """The socketcand-protocol server. Bind happens in the constructor (so `port` is known)."""

    def __init__(
        self,
        channel: str,
        host: str = "127.0.0.1",
        port: int = 0,
        *,
        bus_name: str | None = "can0",
        faults: FaultInjector | None = None,
        send_timeout_s: float = 2.0,
        raw_start_delay_s: float = 0.1,
    ) -> None:
        """channel: the internal virtual channel (SimRobot's bus must use the same);
        bus_name: the CHANNEL clients must open (None: any); faults: for `wmrsim` commands and
        bus_stopped; send_timeout_s: a client that does not read for this long is dropped."""
        self.channel = channel
        self.bus_name = bus_name
        self.faults = faults
        self.send_timeout_s = send_timeout_s
        self.raw_start_delay_s = raw_start_delay_s
        self._bad = _RateLimitedLog()
        self._lock = threading.Lock()
        self._sessions: list[_Session] = []
        self._ended: list[threading.Thread] = []  # reader threads of ended sessions, joined by close()
        self._counters: dict[str, int] = {
            "clients_total": 0,
            "frames_from_clients": 0,
            "frames_to_clients": 0,
            "frames_not_forwarded": 0,
            "dropped_bus_stopped": 0,
            "bad_input": 0,
            "unknown_commands": 0,
            "fault_commands": 0,
        }
        self._stop = threading.Event()
        self._listener = Listener(host, port)
        self.host, self.port = self._listener.host, self._listener.port
        self._accept_thread = threading.Thread(target=self._run_accept, name="hub-accept", daemon=True)
        self._started = False

    def __enter__(self) -> Hub:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def start(self) -> Hub:
        if not self._started:
            self._started = True
            self._accept_thread.start()
        return self

    @property
    def address(self) -> tuple[str, int]:
        return (self.host, self.port)

    @property
    def client_count(self) -> int:
        with self._lock:
            return len(self._sessions)

    def counters(self) -> dict[str, int]:
        with self._lock:
            out = dict(self._counters)
            out["clients_active"] = len(self._sessions)
            return out

    def close(self, timeout_s: float = 2.0) -> None:
        """Stop accepting, end every session, join every thread."""
        self._stop.set()
        self._listener.close()
        if self._started:
            self._accept_thread.join(timeout_s)
        with self._lock:
            sessions = list(self._sessions)
        for s in sessions:
            s.shutdown()
        for s in sessions:
            s.join(timeout_s)
        with self._lock:
            ended = list(self._ended)
        for t in ended:
            if t is not threading.current_thread():
                t.join(timeout_s)

    # --- internals used by sessions ----------------------------------------------------------
    def _count(self, key: str, n: int = 1) -> None:
        with self._lock:
            self._counters[key] = self._counters.get(key, 0) + n

    def _session_ended(self, session: _Session) -> None:
        with self._lock:
            if session in self._sessions:
                self._sessions.remove(session)
            self._ended = [t for t in self._ended if t.is_alive()]
            self._ended.append(session.reader)

    def _relay(self, session: _Session, msg: can.Message) -> None:
        if self.faults is not None and self.faults.bus_stopped:
            self._count("dropped_bus_stopped")
            return
        assert session.bus is not None
        try:
            session.bus.send(msg)
        except can.CanError as exc:
            self._bad.warning("hub: relay failed: %s", exc)
            return
        self._count("frames_from_clients")

    def _wmrsim(self, args: list[str]) -> str:
        self._count("fault_commands")
        if self.faults is None:
            return "< error no fault injector attached >"
        try:
            if len(args) >= 3 and args[0] == "fault":
                self.faults.set(args[1], " ".join(args[2:]))
                log.info("hub: fault %s set to %s", args[1], " ".join(args[2:]))
                return "< ok >"
            if args == ["faults"]:
                return f"< ok {json.dumps(self.faults.snapshot(), separators=(',', ':'))} >"
            if args == ["clear"]:
                self.faults.clear()
                return "< ok >"
            if len(args) == 2 and args[0] == "reboot":
                self.faults.request_reboot(args[1])
                return "< ok >"
            if len(args) == 2 and args[0] == "drop":
                self._listener.request_drop(float(args[1]))
                return "< ok >"
        except ValueError as exc:
            return f"< error {clean_text(str(exc))} >"
        return "< error usage: wmrsim fault NAME VALUE | faults | clear | reboot WHEEL | drop SECONDS >"

    def _run_accept(self) -> None:
        while not self._stop.is_set():
            try:
                if self._listener.take_drop() is not None:
                    with self._lock:
                        sessions = list(self._sessions)
                    log.info("hub: dropping %d client(s) and refusing connections for a while", len(sessions))
                    for s in sessions:
                        s.shutdown()
                got = self._listener.accept(_POLL_S)
                if got is None:
                    continue
                sock, addr = got
            except (OSError, ValueError):
                if self._stop.is_set():
                    return
                time.sleep(_POLL_S)
                continue
            sock.settimeout(self.send_timeout_s)  # bounds sendall; recv only after select
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            session = _Session(self, sock, addr)
            with self._lock:
                if self._stop.is_set():
                    sock.close()
                    return
                self._sessions.append(session)
                self._counters["clients_total"] += 1
            session.start()


def fault_command(host: str, port: int, text: str, timeout_s: float = 2.0) -> str:
    """Send one ``< wmrsim TEXT >`` command (e.g. "fault drop_fraction 0.2") and return the
    reply's inner text ("ok", "ok {...}"); raise RuntimeError on an ``< error >`` reply."""
    with socket.create_connection((host, port), timeout=timeout_s) as sock:
        buf = ""

        def read_message() -> str:
            nonlocal buf
            while ">" not in buf:
                chunk = sock.recv(1024)
                if not chunk:
                    raise RuntimeError("hub closed the connection")
                buf += chunk.decode("ascii", errors="replace")
            end = buf.index(">")
            start = buf.rfind("<", 0, end)
            message, buf = buf[start + 1 : end].strip(), buf[end + 1 :]
            return message

        if read_message() != "hi":
            raise RuntimeError("not a socketcand hub")
        sock.sendall(f"< wmrsim {text} >".encode("ascii"))
        reply = read_message()
    if reply.startswith("error"):
        raise RuntimeError(f"hub refused {text!r}: {reply[5:].strip()}")
    return reply
