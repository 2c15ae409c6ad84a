"""ProcessGuard (one stop for every signal and crash), its test hooks, and the console log handler."""

from __future__ import annotations

import logging
import os
import signal
import sys
import threading
from collections.abc import Iterator

import pytest

from wmr_drive.runtime.console import ConsoleHandler
from wmr_drive.runtime.process import (
    STOP_SIGNALS,
    InjectedCrash,
    ProcessGuard,
    hooks_enabled,
    inject_crash,
    install_test_hooks,
)


@pytest.fixture
def restore_signals() -> Iterator[None]:
    saved = {s: signal.getsignal(s) for s in (*STOP_SIGNALS, signal.SIGUSR1, signal.SIGUSR2, signal.SIGPIPE)}
    try:
        yield
    finally:
        for s, handler in saved.items():
            signal.signal(s, handler)


def test_the_first_request_stamps_the_deadline_and_runs_the_callbacks_once_later_ones_change_nothing() -> None:
    calls: list[str] = []
    guard = ProcessGuard()
    guard.on_stop(lambda: calls.append("a"))
    assert guard.request_stop("first", stamp_s=10.0) is True
    assert guard.request_stop("second", stamp_s=11.0) is False
    assert (guard.stop_requested_s, guard.reason, calls) == (10.0, "first", ["a"])
    assert guard.stop.is_set()
    guard.on_stop(lambda: calls.append("late"))  # registered after the stop: runs at once
    assert calls == ["a", "late"]


def test_a_failing_callback_does_not_keep_the_others_from_running() -> None:
    calls: list[str] = []
    def broken() -> None:
        raise RuntimeError("broken callback")

    guard = ProcessGuard()
    guard.on_stop(broken)
    guard.on_stop(lambda: calls.append("b"))
    guard.request_stop("test")
    assert calls == ["b"] and guard.stop.is_set()


@pytest.mark.parametrize("sig", STOP_SIGNALS, ids=lambda s: s.name)
def test_each_stop_signal_takes_the_stop_path_and_the_previous_handler_comes_back(
    restore_signals: None, sig: signal.Signals
) -> None:
    before = signal.getsignal(sig)
    with ProcessGuard() as guard:
        assert signal.getsignal(sig) != before
        os.kill(os.getpid(), sig)
        assert guard.stop.wait(10.0)
        assert guard.reason == sig.name and guard.crash is None
    assert signal.getsignal(sig) == before


def test_process_ends_leaves_the_stop_signals_ignored_after_the_guard(restore_signals: None) -> None:
    with ProcessGuard(process_ends=True, ignore_sigpipe=True):
        pass
    assert all(signal.getsignal(s) == signal.SIG_IGN for s in STOP_SIGNALS)


def test_an_exception_ending_any_thread_takes_the_stop_and_is_kept_and_logged(
    restore_signals: None, caplog: pytest.LogCaptureFixture
) -> None:
    hooks = (threading.excepthook, sys.excepthook)
    stopped: list[bool] = []

    def boom() -> None:
        raise RuntimeError("bug in a worker")

    with ProcessGuard() as guard:
        guard.on_stop(lambda: stopped.append(True))
        worker = threading.Thread(target=boom, name="worker-1")
        worker.start()
        worker.join()
        assert guard.stop.is_set() and stopped == [True]
        assert isinstance(guard.crash, RuntimeError) and guard.crash_thread == "worker-1"
        assert guard.reason == "unhandled RuntimeError in thread worker-1"
    assert (threading.excepthook, sys.excepthook) == hooks
    record = next(r for r in caplog.records if r.getMessage() == "unhandled exception in thread worker-1")
    assert record.levelno == logging.CRITICAL and record.exc_info is not None


def test_a_thread_ending_with_system_exit_is_not_a_crash(restore_signals: None) -> None:
    with ProcessGuard() as guard:
        worker = threading.Thread(target=sys.exit)
        worker.start()
        worker.join()
        assert guard.crash is None and not guard.stop.is_set()


def test_inject_crash_raises_in_the_named_thread_only(restore_signals: None) -> None:
    release = threading.Event()
    other_done = threading.Event()

    def wait_loop() -> None:
        while not release.wait(0.01):
            pass

    def other() -> None:
        release.wait()
        other_done.set()

    with ProcessGuard() as guard:
        target = threading.Thread(target=wait_loop, name="victim-7")
        bystander = threading.Thread(target=other, name="bystander")
        target.start()
        bystander.start()
        assert inject_crash("victim") == ["victim-7"]
        target.join(10.0)
        assert not target.is_alive()
        assert isinstance(guard.crash, InjectedCrash) and guard.crash_thread == "victim-7"
        assert "injected crash (test hook) at monotonic" in str(guard.crash)
        release.set()
        bystander.join(10.0)
        assert other_done.is_set()


def test_inject_crash_on_the_calling_thread_raises_here() -> None:
    with pytest.raises(InjectedCrash):
        inject_crash(threading.current_thread().name)


def test_test_hooks_are_inert_without_the_environment_variable(restore_signals: None) -> None:
    before = (signal.getsignal(signal.SIGUSR1), signal.getsignal(signal.SIGUSR2))
    assert not hooks_enabled({})
    with ProcessGuard() as guard:
        install_test_hooks(guard, lambda: None, env={"WMR_DRIVE_TEST_CRASH_THREAD": "MainThread"})
        assert (signal.getsignal(signal.SIGUSR1), signal.getsignal(signal.SIGUSR2)) == before


def test_test_hooks_with_the_environment_variable_stall_and_crash_and_are_removed_after(
    restore_signals: None
) -> None:
    before = (signal.getsignal(signal.SIGUSR1), signal.getsignal(signal.SIGUSR2))
    stalls: list[bool] = []
    env = {"WMR_DRIVE_TEST_HOOKS": "1", "WMR_DRIVE_TEST_CRASH_THREAD": "MainThread"}
    with ProcessGuard() as guard:
        install_test_hooks(guard, lambda: stalls.append(True), env=env)
        os.kill(os.getpid(), signal.SIGUSR1)
        with pytest.raises(InjectedCrash):
            os.kill(os.getpid(), signal.SIGUSR2)  # the handler runs on this (the main) thread
            threading.Event().wait(10.0)  # interrupted by the handler, if it has not run yet
    assert stalls == [True]
    assert (signal.getsignal(signal.SIGUSR1), signal.getsignal(signal.SIGUSR2)) == before


# ---------------------------------------------------------------------------- console
def test_a_console_whose_reader_is_gone_never_raises_and_is_silenced() -> None:
    read_fd, write_fd = os.pipe()
    stream = os.fdopen(write_fd, "w", buffering=1)
    os.close(read_fd)  # the reader went away: writes fail with EPIPE (SIGPIPE is ignored by Python)
    handler = ConsoleHandler(stream)
    logger = logging.getLogger("test_console_gone")
    logger.propagate = False
    logger.addHandler(handler)
    try:
        for i in range(5):
            logger.warning("line %d", i)
        handler.flush()
        assert handler.broken and handler.failures >= 1
        assert os.path.samestat(os.fstat(write_fd), os.stat(os.devnull))  # later writes succeed
        logger.warning("after")
        handler.flush()
    finally:
        logger.removeHandler(handler)
        handler.close()
        stream.close()


def test_a_blocked_console_costs_dropped_lines_never_a_blocked_caller() -> None:
    gate = threading.Event()
    lines: list[str] = []

    class Stuck:
        def write(self, text: str) -> int:
            gate.wait()  # a full pipe nobody reads
            lines.append(text)
            return len(text)

        def flush(self) -> None:
            pass

    handler = ConsoleHandler(Stuck(), capacity=2)  # type: ignore[arg-type]
    logger = logging.getLogger("test_console_stuck")
    logger.propagate = False
    logger.addHandler(handler)
    try:
        for i in range(10):
            logger.warning("line %d", i)  # returns although the writer is stuck
        assert handler.dropped >= 7
        gate.set()
        handler.flush()
        assert len(lines) + handler.dropped == 10
        assert lines[0] == "line 0\n"
    finally:
        gate.set()
        logger.removeHandler(handler)
        handler.close()
