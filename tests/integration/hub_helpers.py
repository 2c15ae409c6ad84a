"""Shared by the tests that run `wmr-drive sim` and `wmr-drive run` as processes over the hub:
process start/stop (by pid, always reaped) and a socketcand observer that records every frame."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import can

REPO = Path(__file__).resolve().parents[2]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Frame:
    t_s: float  # monotonic receive time in this process
    can_id: int
    data: bytes

    @property
    def node(self) -> int:  # ODrive CANSimple: id = node << 5 | cmd
        return self.can_id >> 5

    @property
    def cmd(self) -> int:
        return self.can_id & 0x1F


class Observer:
    """A socketcand client (python-can's stock interface) that records every frame it sees."""

    def __init__(self, port: int) -> None:
        self.bus = can.Bus(interface="socketcand", host="127.0.0.1", port=port, channel="can0")
        self.frames: list[Frame] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self.bus.recv(timeout=0.05)
            if msg is not None:
                self.frames.append(Frame(time.monotonic(), msg.arbitration_id, bytes(msg.data)))

    def wait_for(self, predicate: Callable[[Frame], bool], timeout_s: float) -> Frame | None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for f in list(self.frames):
                if predicate(f):
                    return f
            time.sleep(0.01)
        return None

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.bus.shutdown()


def start(args: list[str]) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "wmr_drive.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=env, cwd=REPO)


def stop(proc: subprocess.Popen[str], timeout_s: float = 10.0) -> tuple[int, str]:
    """SIGTERM (if still running), wait, SIGKILL after timeout_s; (exit code, output)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return proc.returncode, out


def wait_exit(proc: subprocess.Popen[str], timeout_s: float) -> tuple[int, str]:
    """Wait for the process to exit by itself; stop it after timeout_s."""
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return stop(proc)
    return proc.returncode, out


@contextmanager
def sim_hub_process(config: Path | str, *overrides: str) -> Iterator[int]:
    """`wmr-drive sim --config CONFIG [--set OVERRIDE ...]` on a free port; yields the port; asserts a clean exit 0."""
    port = free_port()
    sets = [arg for o in overrides for arg in ("--set", o)]
    proc = start(["sim", "--config", str(config), "--set", f"sim.hub.port={port}", *sets])
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        while line and "socketcand hub on" not in line:
            line = proc.stdout.readline()
        assert "socketcand hub on" in line, "wmr-drive sim did not start"
        yield port
    finally:
        rc, out = stop(proc)
        assert rc == 0, out
