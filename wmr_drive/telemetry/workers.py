"""A fixed set of worker threads for the command queries (a waiting reset never blocks the next query).

Unlike `concurrent.futures.ThreadPoolExecutor`, an exception escaping a call is not kept in a
Future nobody reads: it ends its worker thread through `threading.excepthook`, which the daemon
routes to its safe stop (wmr_drive.runtime.process). Calls still queued at shutdown are handed
to `on_drop` instead of being run.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from typing import Generic, TypeVar

__all__ = ["Workers"]

T = TypeVar("T")


class Workers(Generic[T]):
    """`count` daemon threads named `<name>_<i>`, each running `fn(item)` for queued items in turn."""

    def __init__(self, count: int, name: str, fn: Callable[[T], None], on_drop: Callable[[T], None]) -> None:
        if count < 1:
            raise ValueError("count must be >= 1")
        self._fn = fn
        self._on_drop = on_drop
        self._queue: queue.SimpleQueue[tuple[T] | None] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._closed = False
        self._threads = [threading.Thread(target=self._run, name=f"{name}_{i}", daemon=True) for i in range(count)]

    def start(self) -> None:
        for thread in self._threads:
            thread.start()

    def submit(self, item: T) -> None:
        """Queue `item` for the next free worker; RuntimeError once shut down."""
        with self._lock:
            if self._closed:
                raise RuntimeError("workers shut down")
            self._queue.put((item,))

    def shutdown(self) -> None:
        """Take no more items, drop the queued ones (on_drop) and let each worker end after its
        current call; does not wait for them (a call may wait on the drives for seconds)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        while True:
            try:
                entry = self._queue.get_nowait()
            except queue.Empty:
                break
            if entry is not None:
                self._on_drop(entry[0])
        for _ in self._threads:
            self._queue.put(None)

    def _run(self) -> None:
        while (entry := self._queue.get()) is not None:
            self._fn(entry[0])
