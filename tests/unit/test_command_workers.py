"""The telemetry server's command workers: an escaping exception ends its thread through
threading.excepthook (the daemon's safe stop), queued items are dropped at shutdown."""

from __future__ import annotations

import threading

import pytest

from wmr_drive.telemetry.workers import Workers


def test_items_run_on_the_named_workers() -> None:
    done = threading.Event()
    seen: list[tuple[int, str]] = []

    def fn(item: int) -> None:
        seen.append((item, threading.current_thread().name))
        if len(seen) == 3:
            done.set()

    workers: Workers[int] = Workers(2, "wmr-cmd", fn, lambda item: None)
    workers.start()
    for i in range(3):
        workers.submit(i)
    assert done.wait(10.0)
    workers.shutdown()
    assert sorted(i for i, _ in seen) == [0, 1, 2]
    assert {name for _, name in seen} <= {"wmr-cmd_0", "wmr-cmd_1"}


def test_an_exception_escaping_an_item_ends_its_worker_through_the_thread_excepthook(
    monkeypatch: pytest.MonkeyPatch
) -> None:
    hooked: list[tuple[str, BaseException | None]] = []
    got_it = threading.Event()

    def hook(args: threading.ExceptHookArgs) -> None:
        hooked.append((args.thread.name if args.thread else "?", args.exc_value))
        got_it.set()

    monkeypatch.setattr(threading, "excepthook", hook)

    def fn(item: int) -> None:
        raise ValueError(f"bad {item}")

    workers: Workers[int] = Workers(1, "wmr-cmd", fn, lambda item: None)
    workers.start()
    workers.submit(7)
    assert got_it.wait(10.0)
    workers.shutdown()
    assert hooked[0][0] == "wmr-cmd_0" and str(hooked[0][1]) == "bad 7"


def test_shutdown_drops_the_queued_items_and_refuses_new_ones() -> None:
    dropped: list[int] = []
    workers: Workers[int] = Workers(1, "wmr-cmd", lambda item: None, dropped.append)  # never started
    workers.submit(1)
    workers.submit(2)
    workers.shutdown()
    assert dropped == [1, 2]
    with pytest.raises(RuntimeError):
        workers.submit(3)
