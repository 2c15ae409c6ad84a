"""A pseudo-terminal serving a `RoboclawSimRobot` in real time, like a RoboClaw on a USB serial port.

A gap of more than 10 ms between two bytes discards a partial packet (the parser's rule, here
in host time). The delay_s fault delays replies; bus_stopped closes the pty and removes its
link (an unplugged adapter), and a new pty is linked at the same path when it clears.
"""

from __future__ import annotations

import contextlib
import logging
import os
import select
import threading
import time
import tty

from sim_bus.delay_queue import DelayQueue
from sim_bus.roboclaw.protocol import PacketParser
from sim_bus.roboclaw.robot import RoboclawSimRobot

log = logging.getLogger(__name__)


class PtyRoboclawServer:
    """Serves a RoboclawSimRobot on a pseudo-terminal in real time, on its own thread.

    The pty's slave path is symlinked at `link_path`, which a driver opens like a real port.
    Replies are written after the wire time of request + reply at `baudrate` (a pty itself
    has no baud rate) plus the delay_s fault. While bus_stopped is set the pty is closed and the
    link removed (an unplugged adapter); when it clears a new pty is linked at the same path.
    """

    def __init__(self, robot: RoboclawSimRobot, link_path: str, baudrate: int = 115200, *,
                 granularity_s: float = 0.005) -> None:
        self.robot = robot
        self.link_path = link_path
        self.baudrate = baudrate
        self.granularity_s = granularity_s
        self.pty_path: str | None = None
        self.error: BaseException | None = None
        self.opens = 0
        self._master: int | None = None
        self._slave: int | None = None
        self._parser = PacketParser()
        self._pending: DelayQueue[bytes] = DelayQueue()  # replies due at a host time [s]
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._thread: threading.Thread | None = None
        self.started_s = 0.0
        self.stopped_s: float | None = None
        # Where simulated time 0 falls on the monotonic clock, once serving (sim time = monotonic - this).
        self.monotonic_at_sim_zero_s: float | None = None

    def __enter__(self) -> PtyRoboclawServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start(self) -> PtyRoboclawServer:
        """Open the pty, link it and start serving; returns once the link exists."""
        if self._thread is not None:
            raise RuntimeError("already started")
        self._open_pty()
        self.started_s = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="roboclaw-pty", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop serving, close the pty and remove the link."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        self._close_pty()
        if self.stopped_s is None:
            self.stopped_s = time.monotonic()

    # --- pty ----------------------------------------------------------------------------------
    def _open_pty(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no line discipline: bytes pass unchanged
        os.set_blocking(master, False)
        path = os.ttyname(slave)
        tmp = f"{self.link_path}.tmp-{os.getpid()}"
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        os.symlink(path, tmp)
        os.replace(tmp, self.link_path)  # atomic: a reader sees the old link or the new one
        self._master, self._slave, self.pty_path = master, slave, path
        self._parser.reset()
        self.opens += 1

    def _close_pty(self) -> None:
        if self._master is None:
            return
        with contextlib.suppress(OSError):
            if os.path.islink(self.link_path) and os.readlink(self.link_path) == self.pty_path:
                os.unlink(self.link_path)
        for fd in (self._master, self._slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = None
        self.pty_path = None
        self._pending.clear()

    # --- serving ------------------------------------------------------------------------------
    def _run(self) -> None:
        robot = self.robot
        wall0 = time.monotonic()
        sim0 = robot.t_s
        self.monotonic_at_sim_zero_s = wall0 - sim0
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                robot.advance_to(sim0 + now - wall0)
                stopped = robot.faults.bus_stopped
                if stopped and self._master is not None:
                    log.info("roboclaw sim: port closed (bus_stopped)")
                    self._close_pty()
                elif not stopped and self._master is None:
                    self._open_pty()
                    log.info("roboclaw sim: port reopened at %s -> %s", self.link_path, self.pty_path)
                master = self._master
                if master is None:
                    self._stop.wait(self.granularity_s)
                    continue
                for reply in self._pending.pop_due(now):
                    with contextlib.suppress(BlockingIOError):
                        os.write(master, reply)
                wait = max(0.0, min(self.granularity_s, self._pending.next_due_s() - now))
                ready, _, _ = select.select([master], [], [], wait)
                if not ready:
                    continue
                try:
                    data = os.read(master, 4096)
                except (BlockingIOError, InterruptedError):
                    continue
                now = time.monotonic()
                for packet in self._parser.feed(data, now):
                    robot.advance_to(sim0 + now - wall0)
                    reply = robot.handle(packet)
                    if reply:
                        due = now + (len(packet) + len(reply)) * 10.0 / self.baudrate + robot.reply_delay_s()
                        self._pending.push(due, reply)
        except BaseException as exc:  # the server thread must not die silently
            self.error = exc
            log.exception("roboclaw sim: server thread failed")
