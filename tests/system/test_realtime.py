"""apply_realtime: SCHED_FIFO for the calling thread only, locked memory, one warning when refused."""

from __future__ import annotations

import ast
import ctypes
import os
import resource
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from wmr_drive.runtime.realtime import apply_realtime

REPO = Path(__file__).resolve().parents[2]
linux_only = pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="needs Linux scheduling")


def _munlockall() -> None:
    ctypes.CDLL(None, use_errno=True).munlockall()


def _in_a_thread(priority: int) -> tuple[str | None, int, int, int]:
    """apply_realtime on a fresh thread: (result, policy there, priority there, main thread's policy).

    The thread puts itself back to SCHED_OTHER and memory is unlocked before returning, so the
    test runner is left as it was.
    """
    outcome: list[tuple[str | None, int, int]] = []
    errors: list[BaseException] = []

    def body() -> None:
        try:
            result = apply_realtime(priority)
            policy = os.sched_getscheduler(0)
            prio = os.sched_getparam(0).sched_priority
            outcome.append((result, policy, prio))
            if policy != os.SCHED_OTHER:
                os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except BaseException as exc:
            errors.append(exc)
        finally:
            _munlockall()

    thread = threading.Thread(target=body, name="rt-probe")
    thread.start()
    thread.join(10.0)
    assert not thread.is_alive()
    assert errors == []  # apply_realtime must never raise
    result, policy, prio = outcome[0]
    return result, policy, prio, os.sched_getscheduler(0)


@linux_only
def test_apply_realtime_returns_none_or_one_warning_and_never_raises() -> None:
    result, policy, prio, main_policy = _in_a_thread(10)
    if result is None:
        assert (policy, prio) == (os.SCHED_FIFO, 10)
    else:
        assert isinstance(result, str)
        assert result  # a non-empty, loggable text
        assert "\n" not in result  # one log line
    assert main_policy == os.SCHED_OTHER  # only the calling thread changes


@linux_only
def test_an_impossible_priority_is_a_warning_not_an_exception() -> None:
    result, policy, _prio, _main = _in_a_thread(1000)  # SCHED_FIFO priorities are 1..99
    assert isinstance(result, str)
    assert "1000" in result
    assert policy == os.SCHED_OTHER


_CAP_IPC_LOCK, _CAP_SYS_NICE, _CAP_SYS_RESOURCE = 14, 23, 24  # <linux/capability.h>
_PR_CAPBSET_DROP = 24  # <linux/prctl.h>


def _has_capability(cap: int) -> bool:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("CapEff:"):
            return bool(int(line.split()[1], 16) >> cap & 1)
    return False


def _without_realtime_rights() -> None:
    """Child set-up: no RLIMIT_RTPRIO, a small RLIMIT_MEMLOCK, and (as root) neither capability
    that bypasses them, dropped from the bounding set so exec cannot regain them."""
    resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
    resource.setrlimit(resource.RLIMIT_MEMLOCK, (64 * 1024, 64 * 1024))
    libc = ctypes.CDLL(None, use_errno=True)
    for cap in (_CAP_SYS_NICE, _CAP_IPC_LOCK):
        libc.prctl(_PR_CAPBSET_DROP, cap, 0, 0, 0)  # fails harmlessly when not root


@linux_only
def test_a_refusing_system_yields_one_warning_naming_both_unit_settings() -> None:
    code = "from wmr_drive.runtime.realtime import apply_realtime; print(repr(apply_realtime(50)))"
    result = subprocess.run(
        [sys.executable, "-c", code],
        cwd=REPO,
        preexec_fn=_without_realtime_rights,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    warning = ast.literal_eval(result.stdout)  # the repr of a str or None, printed by the child
    assert isinstance(warning, str)
    assert "LimitRTPRIO=50" in warning
    assert "LimitMEMLOCK=infinity" in warning


def _with_the_units_limits_only() -> None:
    """Child set-up: the unit's LimitRTPRIO=80 and LimitMEMLOCK=infinity, and no capability
    that would bypass them (as the unprivileged service user has none)."""
    resource.setrlimit(resource.RLIMIT_RTPRIO, (80, 80))
    resource.setrlimit(resource.RLIMIT_MEMLOCK, (resource.RLIM_INFINITY, resource.RLIM_INFINITY))
    libc = ctypes.CDLL(None, use_errno=True)
    for cap in (_CAP_SYS_NICE, _CAP_IPC_LOCK):
        libc.prctl(_PR_CAPBSET_DROP, cap, 0, 0, 0)


@linux_only
def test_the_units_rlimits_alone_grant_fifo_and_locked_memory() -> None:
    # Where even this process cannot get SCHED_FIFO (no rights here, or an RT-group-scheduling
    # kernel with no budget for our cgroup), the question cannot be answered: skip.
    probe, _policy, _prio, _main = _in_a_thread(10)
    if probe is not None:
        pytest.skip(f"this machine refuses realtime here: {probe}")
    infinity = resource.RLIM_INFINITY
    rtprio_hard = resource.getrlimit(resource.RLIMIT_RTPRIO)[1]
    memlock_hard = resource.getrlimit(resource.RLIMIT_MEMLOCK)[1]
    hard_limits_suffice = (rtprio_hard == infinity or rtprio_hard >= 80) and memlock_hard == infinity
    if not (hard_limits_suffice or _has_capability(_CAP_SYS_RESOURCE)):
        pytest.skip("cannot raise the rlimits to the unit's values here (no CAP_SYS_RESOURCE)")
    code = (
        "import os; from wmr_drive.runtime.realtime import apply_realtime; r = apply_realtime(50); "
        "print(repr((r, os.sched_getscheduler(0) == os.SCHED_FIFO, os.sched_getparam(0).sched_priority)))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code],
        cwd=REPO,
        preexec_fn=_with_the_units_limits_only,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    # No warning, and the thread runs SCHED_FIFO at 50 (50 <= RLIMIT_RTPRIO 80).
    assert ast.literal_eval(result.stdout) == (None, True, 50)
