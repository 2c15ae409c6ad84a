"""How a wmr-drive process ends: one stop path for every signal and every unhandled exception.

`ProcessGuard` (a context manager; the daemon, `wmr-drive sim` and the CLI clients use it) routes
SIGTERM, SIGINT, SIGHUP (a closed terminal, a dropped SSH session) and SIGQUIT to one stop: the
first request stamps the stop deadline (`stop_requested_s`, monotonic seconds) and runs the stop
callbacks (the daemon's: zero and IDLE on the next control cycle); later ones are logged and change
nothing, so a second Ctrl-C never skips the safe stop. With `crashes=True` an exception that ends
any thread (`threading.excepthook`) or reaches `sys.excepthook` (e.g. from a callback of a native
library) takes the same stop and is kept in `crash`: the daemon then exits `EXIT_CRASH`. Leaving
the guard restores the previous handlers and hooks.

Signal handlers run on the main thread between two bytecodes, possibly while it holds the lock
of an Event they would set: the handler only queues the request (`queue.SimpleQueue.put` is
reentrant) and the guard's own thread runs the callbacks.

Test hooks, inert unless WMR_DRIVE_TEST_HOOKS=1 (`install_test_hooks`): SIGUSR1 calls the given
`stall`; with WMR_DRIVE_TEST_CRASH_THREAD=NAME, SIGUSR2 raises `InjectedCrash` in every thread
whose name starts with NAME.
"""

from __future__ import annotations

import logging
import os
import queue
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from types import FrameType, TracebackType
from typing import Any

__all__ = [
    "EXIT_CRASH", "STOP_SIGNALS", "InjectedCrash", "ProcessGuard", "hooks_enabled", "inject_crash",
    "install_test_hooks",
]

log = logging.getLogger("wmr_drive")

EXIT_CRASH = 4  # an unhandled exception ended a thread; the drives were stopped first (= run-time error)
STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP, signal.SIGQUIT)
TEST_HOOKS_ENV = "WMR_DRIVE_TEST_HOOKS"
CRASH_THREAD_ENV = "WMR_DRIVE_TEST_CRASH_THREAD"

_SignalHandler = Callable[[int, FrameType | None], Any] | int | None


class ProcessGuard:
    """While entered: stop signals and (with `crashes`) unhandled exceptions call one stop.

    `stop` (given or new) is set on the first request, after the callbacks of `on_stop` ran.
    Signals are installed only on the main thread (Python allows no other); hooks always.
    `ignore_sigpipe`: a write to a closed pipe raises EPIPE instead of killing the process.
    `process_ends`: the process exits right after the guard (a CLI command), so on exit the stop
    signals are ignored instead of restored: a late one (a second Ctrl-C) cannot cut the final
    teardown short or replace the exit code by a kill.
    One guard at a time per process (nested guards restore in reverse order).
    """

    def __init__(
        self,
        stop: threading.Event | None = None,
        *,
        signals: Iterable[signal.Signals] = STOP_SIGNALS,
        crashes: bool = True,
        ignore_sigpipe: bool = False,
        process_ends: bool = False,
    ) -> None:
        self.stop = stop if stop is not None else threading.Event()
        self.stop_requested_s: float | None = None  # monotonic time of the first request [s]
        self.reason: str | None = None  # what asked first: "SIGTERM", "unhandled ... in thread ..."
        self.crash: BaseException | None = None  # the first unhandled exception
        self.crash_thread: str | None = None
        self._signals = tuple(signals)
        self._crashes = crashes
        self._ignore_sigpipe = ignore_sigpipe
        self._process_ends = process_ends
        self._callbacks: list[Callable[[], None]] = []
        self._lock = threading.Lock()
        self._requests: queue.SimpleQueue[tuple[int, float] | None] = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        self._previous_signals: dict[int, _SignalHandler] = {}
        self._previous_hooks: tuple[Any, Any] | None = None

    # ------------------------------------------------------------------ requests
    def on_stop(self, callback: Callable[[], None]) -> None:
        """Run `callback` on the first stop request (at once if one already came)."""
        with self._lock:
            self._callbacks.append(callback)
            already = self.stop_requested_s is not None
        if already:
            _call(callback)

    def request_stop(self, reason: str, stamp_s: float | None = None) -> bool:
        """Ask for the stop from any thread (not a signal handler); True for the first request."""
        stamp_s = time.monotonic() if stamp_s is None else stamp_s
        with self._lock:
            first = self.stop_requested_s is None
            if first:
                self.stop_requested_s, self.reason = stamp_s, reason
            callbacks = list(self._callbacks) if first else []
        for callback in callbacks:  # first: the drives' stop must not wait for a log line
            _call(callback)
        self.stop.set()
        if first:
            log.warning("%s: stopping", reason)
        else:
            log.warning("%s while stopping: the stop already under way continues", reason)
        return first

    def report_crash(self, exc: BaseException, thread_name: str | None = None,
                     tb: TracebackType | None = None) -> None:
        """An unhandled exception ended `thread_name` (default: this thread): stop, then log it."""
        stamp_s = time.monotonic()
        name = thread_name or threading.current_thread().name
        with self._lock:
            if self.crash is None:
                self.crash, self.crash_thread = exc, name
        self.request_stop(f"unhandled {type(exc).__name__} in thread {name}", stamp_s)
        log.critical("unhandled exception in thread %s", name,
                     exc_info=(type(exc), exc, tb if tb is not None else exc.__traceback__))

    def handle(self, signum: signal.Signals, action: Callable[[], None]) -> None:
        """While entered, `signum` runs `action` in the signal handler (keep it short); restored on exit."""
        if threading.current_thread() is threading.main_thread():
            self._install(signum, lambda _signum, _frame: action())

    # ------------------------------------------------------------------ context
    def __enter__(self) -> ProcessGuard:
        self._thread = threading.Thread(target=self._serve, name="wmr-signals", daemon=True)
        self._thread.start()
        if threading.current_thread() is threading.main_thread():
            for signum in self._signals:
                self._install(signum, self._on_signal)
            if self._ignore_sigpipe:
                self._install(signal.SIGPIPE, signal.SIG_IGN)
        if self._crashes:
            self._previous_hooks = (threading.excepthook, sys.excepthook)
            threading.excepthook = self._thread_excepthook
            sys.excepthook = self._sys_excepthook
        return self

    def __exit__(self, *exc_info: object) -> None:
        for signum, previous in reversed(self._previous_signals.items()):
            if self._process_ends and signum in self._signals:
                previous = signal.SIG_IGN
            signal.signal(signum, signal.SIG_DFL if previous is None else previous)
        self._previous_signals.clear()
        if self._previous_hooks is not None:
            threading.excepthook, sys.excepthook = self._previous_hooks
            self._previous_hooks = None
        if self._thread is not None:
            self._requests.put(None)  # after any request still queued: those are served first
            self._thread.join(1.0)
            self._thread = None

    # ------------------------------------------------------------------ internals
    def _install(self, signum: int, handler: _SignalHandler) -> None:
        previous = signal.signal(signum, handler)
        self._previous_signals.setdefault(signum, previous)

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        self._requests.put((signum, time.monotonic()))  # the deadline counts from the signal

    def _serve(self) -> None:
        while (item := self._requests.get()) is not None:
            signum, stamp_s = item
            self.request_stop(signal.Signals(signum).name, stamp_s)

    def _thread_excepthook(self, args: threading.ExceptHookArgs) -> None:
        if args.exc_type is SystemExit:  # as the default hook: a thread may end itself that way
            return
        exc = args.exc_value if args.exc_value is not None else args.exc_type()
        self.report_crash(exc, args.thread.name if args.thread is not None else None, args.exc_traceback)

    def _sys_excepthook(self, exc_type: type[BaseException], exc: BaseException,
                        tb: TracebackType | None) -> None:
        self.report_crash(exc, None, tb)


def _call(callback: Callable[[], None]) -> None:
    try:
        callback()
    except BaseException:  # one failing callback (even SystemExit) never keeps the others from stopping
        log.exception("stop callback %r failed", callback)


# ---------------------------------------------------------------------------- test hooks
class InjectedCrash(BaseException):
    """The crash a test hook injects. A BaseException, so that the threads' `except Exception`
    guards (for expected failures) do not absorb it: it stands for a bug that escapes them. The
    message carries the monotonic time it was raised, so a test can time the stop from it."""

    def __init__(self, *args: object) -> None:
        super().__init__(*(args or (f"injected crash (test hook) at monotonic {time.monotonic():.6f} s",)))


def hooks_enabled(env: Mapping[str, str] | None = None) -> bool:
    """True when WMR_DRIVE_TEST_HOOKS=1."""
    return (os.environ if env is None else env).get(TEST_HOOKS_ENV) == "1"


def inject_crash(thread_prefix: str) -> list[str]:
    """Raise InjectedCrash in every live thread whose name starts with `thread_prefix`.

    Another thread gets it asynchronously, at its next Python instruction (a thread blocked in a
    wait gets it when the wait returns); the calling thread (the main thread, from a signal
    handler) gets it here. Returns the names of the threads hit.
    """
    import ctypes

    hit: list[str] = []
    myself = False
    for thread in threading.enumerate():
        if not thread.name.startswith(thread_prefix) or thread.ident is None:
            continue
        hit.append(thread.name)
        if thread is threading.current_thread():
            myself = True
        else:
            ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(thread.ident), ctypes.py_object(InjectedCrash))
    if myself:
        raise InjectedCrash()
    return hit


def install_test_hooks(guard: ProcessGuard, stall: Callable[[], None], env: Mapping[str, str] | None = None) -> None:
    """With WMR_DRIVE_TEST_HOOKS=1: SIGUSR1 calls `stall`; with WMR_DRIVE_TEST_CRASH_THREAD=NAME
    as well, SIGUSR2 injects a crash into the threads named NAME*. Nothing otherwise."""
    environ = os.environ if env is None else env
    if not hooks_enabled(environ):
        return
    guard.handle(signal.SIGUSR1, stall)
    target = environ.get(CRASH_THREAD_ENV, "")
    if target:
        guard.handle(signal.SIGUSR2, lambda: _inject_from_signal(target))


def _inject_from_signal(target: str) -> None:
    if not inject_crash(target):
        log.warning("test hook: no thread named %s*", target)
