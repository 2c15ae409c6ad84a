"""Frames held back by the delay_s fault until their due time, shared by every emulated device.

Items come out in (due time, arrival) order: two items due at the same instant leave in the
order they were pushed, so a delayed stream keeps its order.
"""

from __future__ import annotations

import heapq
import math
from typing import Generic, TypeVar

T = TypeVar("T")


class DelayQueue(Generic[T]):
    """Items released at their due time [s] (the simulated or the host's clock, the owner's choice)."""

    def __init__(self) -> None:
        self._heap: list[tuple[float, int, T]] = []
        self._seq = 0  # arrival number: orders equal due times and keeps items from being compared

    def __len__(self) -> int:
        return len(self._heap)

    def push(self, due_s: float, item: T) -> None:
        """Hold item until due_s [s]."""
        self._seq += 1
        heapq.heappush(self._heap, (due_s, self._seq, item))

    def next_due_s(self) -> float:
        """The earliest due time [s], inf when empty."""
        return self._heap[0][0] if self._heap else math.inf

    def pop_due(self, until_s: float) -> list[T]:
        """Remove and return every item due at or before until_s [s], in order."""
        out: list[T] = []
        while self._heap and self._heap[0][0] <= until_s:
            out.append(heapq.heappop(self._heap)[2])
        return out

    def clear(self) -> None:
        self._heap.clear()
