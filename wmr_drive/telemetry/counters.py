"""Integer counters shared by the telemetry threads, zenoh's callback threads and the control thread."""

from __future__ import annotations

import threading

__all__ = ["Counters"]


class Counters:
    """Integer counters shared by the publisher threads and zenoh's callback threads."""

    def __init__(self, names: tuple[str, ...]) -> None:
        self._lock = threading.Lock()
        self._values = dict.fromkeys(names, 0)

    def add(self, name: str, n: int = 1) -> None:
        with self._lock:
            self._values[name] = self._values.get(name, 0) + n

    def snapshot(self) -> dict[str, int]:
        with self._lock:
            return dict(self._values)
