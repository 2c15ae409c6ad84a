"""Realtime scheduling and locked memory for the control thread.

`apply_realtime` is called ON the control thread (e.g. as the runner's on_start hook): on Linux
`sched_setscheduler(0, ...)` acts on the calling thread only, so telemetry and the rest keep
normal priority. Memory locking is process-wide. An unprivileged user may do both when the
unit grants the limits (LimitRTPRIO=, LimitMEMLOCK=infinity); no capability is needed.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import platform
import resource

__all__ = ["apply_realtime", "mlockall_flags"]


def mlockall_flags() -> int:
    """MCL_CURRENT | MCL_FUTURE for this architecture (<asm/mman.h>; Python 3.11 has no constants)."""
    machine = platform.machine().lower()
    if machine.startswith(("ppc", "powerpc", "sparc", "alpha")):
        return 0x2000 | 0x4000
    return 1 | 2


def apply_realtime(priority: int) -> str | None:
    """Give the calling thread SCHED_FIFO at `priority` (1..99) and lock all memory.

    Returns None when both took effect, or one warning text naming what the system refused
    and the setting that would allow it; the daemon logs it once and runs on. Never raises.
    """
    problems: list[str] = []
    try:
        problem = _set_fifo(priority)
    except Exception as exc:  # never raise into the daemon's start-up
        problem = f"SCHED_FIFO {priority} failed: {exc!r}"
    if problem:
        problems.append(problem)
    try:
        problem = _lock_memory()
    except Exception as exc:
        problem = f"mlockall failed: {exc!r}"
    if problem:
        problems.append(problem)
    if not problems:
        return None
    return "realtime not fully applied, running on: " + "; ".join(problems)


def _set_fifo(priority: int) -> str | None:
    if not hasattr(os, "sched_setscheduler"):
        return "SCHED_FIFO is not available on this platform"
    low = os.sched_get_priority_min(os.SCHED_FIFO)
    high = os.sched_get_priority_max(os.SCHED_FIFO)
    if not low <= priority <= high:
        return f"SCHED_FIFO priority {priority} outside {low}..{high}"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        soft, _hard = resource.getrlimit(resource.RLIMIT_RTPRIO)
        limit = "unlimited" if soft == resource.RLIM_INFINITY else str(soft)
        return (
            f"SCHED_FIFO {priority} refused (RLIMIT_RTPRIO is {limit}; set LimitRTPRIO={priority} "
            "or higher in the unit, or run with CAP_SYS_NICE)"
        )
    except OSError as exc:
        return f"SCHED_FIFO {priority} refused: {exc.strerror or exc}"
    return None


def _lock_memory() -> str | None:
    soft, _hard = resource.getrlimit(resource.RLIMIT_MEMLOCK)
    if soft != resource.RLIM_INFINITY and not _has_cap_ipc_lock():
        # mlockall could succeed under a finite limit, but with MCL_FUTURE every later
        # allocation past it would fail (MemoryError, no new threads): refuse up front.
        return (
            f"memory not locked: RLIMIT_MEMLOCK is {soft} bytes (set LimitMEMLOCK=infinity "
            "in the unit, or run with CAP_IPC_LOCK)"
        )
    libc_name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(libc_name, use_errno=True)
        mlockall = libc.mlockall
    except (OSError, AttributeError):
        return "mlockall is not available on this platform"
    mlockall.argtypes = [ctypes.c_int]
    mlockall.restype = ctypes.c_int
    if mlockall(mlockall_flags()) == 0:
        return None
    return f"mlockall refused: {os.strerror(ctypes.get_errno())}"


_CAP_IPC_LOCK = 14  # <linux/capability.h>


def _has_cap_ipc_lock() -> bool:
    """True if CAP_IPC_LOCK is in this process's effective set (/proc/self/status CapEff)."""
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("CapEff:"):
                    return bool(int(line.split()[1], 16) >> _CAP_IPC_LOCK & 1)
    except (OSError, ValueError, IndexError):
        pass
    return False
