"""Process plumbing for `wmr-drive bench`: child processes, a fake $NOTIFY_SOCKET, CPU accounting.

Every child runs this interpreter (`sys.executable -m ...`) from the repository root, in its own
process group, and is stopped by pid (SIGTERM, then SIGKILL after a grace period). CPU time comes
from the kernel's accounting in /proc/<pid>/stat (utime + stime, all threads, dead ones included)
and, per thread, from /proc/<pid>/task/<tid>/stat; the whole machine's busy time from /proc/stat.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
RESULT_TAG = "BENCH-RESULT "  # a child's result line: the tag, then one JSON object
CLOCK_TICKS_PER_S = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
# How children start: this interpreter, and with `use_compiled` the compiled copy of `make fast`
# first on PYTHONPATH (-P: the working directory, the repository root, must not come first).
_child_python: list[str] = [sys.executable]
_child_env: dict[str, str] = {}


def use_compiled(tree: Path | None) -> None:
    """Start every later child (and `child_command`) on the compiled copy in `tree` (None: the
    pure-Python sources)."""
    global _child_python, _child_env
    if tree is None:
        _child_python, _child_env = [sys.executable], {}
        return
    path = os.environ.get("PYTHONPATH")
    _child_python = [sys.executable, "-P"]
    _child_env = {"PYTHONPATH": str(tree) + (os.pathsep + path if path else "")}


def child_command(argv: Sequence[str]) -> tuple[list[str], dict[str, str]]:
    """The argv and environment of a child running `python argv...` the way `use_compiled` set."""
    return [*_child_python, *argv], {**os.environ, **_child_env}


def free_port() -> int:
    """A TCP port that was free on 127.0.0.1 a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Child:
    """A child process with its combined stdout/stderr collected by a reader thread."""

    def __init__(self, argv: Sequence[str], env: Mapping[str, str] | None = None) -> None:
        command, base_env = child_command(argv)
        self.started_s = time.monotonic()  # just before spawning [s, monotonic]
        self.proc = subprocess.Popen(
            command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env={**base_env, "PYTHONUNBUFFERED": "1", **(env or {})}, cwd=REPO, start_new_session=True,
        )
        self.lines: list[str] = []
        self._cond = threading.Condition()
        self._reader = threading.Thread(target=self._read, name="bench-child-reader", daemon=True)
        self._reader.start()

    @property
    def pid(self) -> int:
        return self.proc.pid

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with self._cond:
                self.lines.append(line.rstrip("\n"))
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def wait_line(self, needle: str, timeout_s: float) -> str:
        """The first output line containing `needle`; RuntimeError if the child dies or is too slow."""
        deadline_s = time.monotonic() + timeout_s
        seen = 0
        with self._cond:
            while True:
                for line in self.lines[seen:]:
                    if needle in line:
                        return line
                seen = len(self.lines)
                remaining_s = deadline_s - time.monotonic()
                if remaining_s <= 0 or (self.proc.poll() is not None and not self._reader.is_alive()):
                    raise RuntimeError(f"child {self.proc.args!r}: no line with {needle!r} within {timeout_s} s "
                                       f"(exit {self.proc.poll()}); output tail:\n" + "\n".join(self.lines[-20:]))
                self._cond.wait(min(remaining_s, 0.1))

    def send_signal(self, sig: int) -> None:
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.proc.pid, sig)

    def stop(self, timeout_s: float = 10.0, sig: int = signal.SIGTERM) -> int:
        """Resume (if stopped), signal, reap; SIGKILL when it does not exit within `timeout_s`."""
        if self.proc.poll() is None:
            self.send_signal(signal.SIGCONT)
            self.send_signal(sig)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.send_signal(signal.SIGKILL)
                self.proc.wait(timeout_s)
        self._reader.join(2.0)
        return int(self.proc.returncode)

    def output(self) -> str:
        with self._cond:
            return "\n".join(self.lines)


class NotifyListener:
    """A fake service manager: the unix datagram socket for $NOTIFY_SOCKET, stamping READY=1's arrival."""

    def __init__(self) -> None:
        # Our own short directory: sun_path holds at most 107 bytes.
        self._directory = tempfile.mkdtemp(prefix="wmr-bench-")
        self.address = os.path.join(self._directory, "notify.sock")
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self._sock.bind(self.address)
        self._sock.settimeout(0.05)  # how often the receiver checks for close() [s]
        self.ready_s: float | None = None  # monotonic arrival time of READY=1 [s]
        self._ready = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._receive, name="bench-notify", daemon=True)
        self._thread.start()

    def _receive(self) -> None:
        while not self._stop.is_set():
            try:
                data = self._sock.recv(4096)
            except TimeoutError:
                continue
            except OSError:
                return
            arrival_s = time.monotonic()
            if self.ready_s is None and b"READY=1" in data.split(b"\n"):
                self.ready_s = arrival_s
                self._ready.set()

    def wait_ready(self, timeout_s: float) -> float | None:
        """The arrival time of READY=1 [monotonic s], or None if it did not come within `timeout_s`."""
        self._ready.wait(timeout_s)
        return self.ready_s

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self._sock.close()
        shutil.rmtree(self._directory, ignore_errors=True)


def process_cpu_s(pid: int) -> float:
    """User + system CPU time of process `pid` so far, all threads [s] (10 ms resolution)."""
    return sum(process_user_system_s(pid))


def process_user_system_s(pid: int) -> tuple[float, float]:
    """(user, system) CPU time of process `pid` so far, all threads [s] (10 ms resolution)."""
    fields = _stat_fields(Path(f"/proc/{pid}/stat"))
    return int(fields[11]) / CLOCK_TICKS_PER_S, int(fields[12]) / CLOCK_TICKS_PER_S


def thread_cpu_s(pid: int) -> dict[str, float]:
    """CPU time so far of the live threads of `pid`, summed by thread name (comm) [s]."""
    out: dict[str, float] = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            comm = (task / "comm").read_text().strip()
            fields = _stat_fields(task / "stat")
        except OSError:  # the thread ended meanwhile
            continue
        out[comm] = out.get(comm, 0.0) + (int(fields[11]) + int(fields[12])) / CLOCK_TICKS_PER_S
    return out


def system_cpu_s() -> tuple[float, float]:
    """(busy, total) CPU time of the whole machine so far, all cores [s]."""
    with open("/proc/stat", encoding="ascii") as fh:
        values = [int(v) for v in fh.readline().split()[1:]]
    idle = values[3] + (values[4] if len(values) > 4 else 0)  # idle + iowait
    total = sum(values[:8])  # user nice system idle iowait irq softirq steal (guest is inside user)
    return (total - idle) / CLOCK_TICKS_PER_S, total / CLOCK_TICKS_PER_S


def _stat_fields(path: Path) -> list[str]:
    """The fields after `pid (comm)` of a /proc stat file (comm may hold spaces and parentheses)."""
    text = path.read_text()
    return text[text.rindex(")") + 2:].split()  # [0] is field 3 (state): utime, stime are [11], [12]
