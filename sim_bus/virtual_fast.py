"""python-can's `virtual` bus with a cheap hop per frame, for lock-step simulation.

`can.interfaces.virtual.VirtualBus` deep-copies every frame once per receiver through the `copy`
module and moves it through a `queue.Queue` (a lock and a condition per put and per get); in a
lock-step `simulate` that hop was a quarter of the whole run. This subclass keeps the channel
registry, `recv`, `send` and every observable of a frame (each receiver gets its own Message with
its own data bytes, stamped, on the channel, `is_rx` as python-can sets it) and makes the hop cheap:

- the copy is a new Message with its slots filled directly (no `copy`, no keyword parsing);
- its own receive queue is a `FrameQueue`: a deque (append and popleft are atomic in CPython)
  with a condition used only while a reader blocks in `recv(timeout > 0)`;
- `recv(timeout=0)` without filters is one popleft;
- `send_owned(msg)` (the simulated robot's frames) hands the frame itself to the first receiver.

It interoperates with plain `virtual` buses on the same channel (tests attach those to watch or
disturb the bus): they put into a FrameQueue through the same `put`, and this bus puts into
their `queue.Queue`s. A bounded `rx_queue_size` keeps python-can's own queue (its blocking put).
"""

from __future__ import annotations

import queue
import threading
import time
from collections import deque
from typing import Any

import can
from can.interfaces.virtual import VirtualBus, channels_lock

__all__ = ["FastVirtualBus", "FrameQueue", "open_virtual"]

_new_message = can.Message.__new__


def _copy(msg: can.Message) -> can.Message:
    """A new Message with msg's frame fields and its own data bytes (timestamp, channel and
    is_rx are the sender's to set)."""
    copy = _new_message(can.Message)
    copy.arbitration_id = msg.arbitration_id
    copy.is_extended_id = msg.is_extended_id
    copy.is_remote_frame = msg.is_remote_frame
    copy.is_error_frame = msg.is_error_frame
    copy.dlc = msg.dlc
    copy.data = bytearray(msg.data)  # each receiver its own bytes
    copy.is_fd = msg.is_fd
    copy.bitrate_switch = msg.bitrate_switch
    copy.error_state_indicator = msg.error_state_indicator
    return copy


class FrameQueue:
    """An unbounded FIFO of frames with `queue.Queue`'s put/get/get_nowait; see the module docstring."""

    def __init__(self) -> None:
        self._items: deque[can.Message] = deque()
        self._cond = threading.Condition(threading.Lock())
        self._waiting = 0  # readers blocked in get(): only then does put() take the condition

    def put(self, item: can.Message, block: bool = True, timeout: float | None = None) -> None:
        """Append `item` (never blocks: the queue is unbounded) and wake a blocked reader."""
        self._items.append(item)
        if self._waiting:
            with self._cond:
                self._cond.notify()

    def put_nowait(self, item: can.Message) -> None:
        self.put(item, block=False)

    def get_nowait(self) -> can.Message:
        try:
            return self._items.popleft()
        except IndexError:
            raise queue.Empty from None

    def pop_or_none(self) -> can.Message | None:
        """The oldest frame, or None at once (no exception: the end of every drain is here)."""
        items = self._items
        if not items:
            return None
        try:
            return items.popleft()
        except IndexError:  # another reader took it in between
            return None

    def get(self, block: bool = True, timeout: float | None = None) -> can.Message:
        """The oldest frame; waits up to `timeout` [s] (None: forever) if `block`; queue.Empty if none."""
        items = self._items
        try:
            return items.popleft()
        except IndexError:
            if not block or (timeout is not None and timeout <= 0.0):
                raise queue.Empty from None
        deadline_s = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            # Counted before the last look: a put() after it sees a waiter and notifies.
            self._waiting += 1
            try:
                while True:
                    try:
                        return items.popleft()
                    except IndexError:
                        pass
                    if deadline_s is None:
                        self._cond.wait()
                        continue
                    remaining_s = deadline_s - time.monotonic()
                    if remaining_s <= 0.0:
                        raise queue.Empty
                    self._cond.wait(remaining_s)
            finally:
                self._waiting -= 1

    def qsize(self) -> int:
        return len(self._items)

    def empty(self) -> bool:
        return not self._items


class FastVirtualBus(VirtualBus):
    """A VirtualBus whose frames hop cheaply; see the module docstring."""

    def __init__(self, channel: Any = "channel-0", receive_own_messages: bool = False,
                 rx_queue_size: int = 0, preserve_timestamps: bool = False, **kwargs: Any) -> None:
        super().__init__(channel=channel, receive_own_messages=receive_own_messages, rx_queue_size=rx_queue_size,
                         preserve_timestamps=preserve_timestamps, **kwargs)
        self._fast: FrameQueue | None = None
        if rx_queue_size == 0:
            with channels_lock:  # swap our queue in the channel's list for a FrameQueue, in place
                fast = self._fast = FrameQueue()
                index = next(i for i, q in enumerate(self.channel) if q is self.queue)
                self.channel[index] = fast  # type: ignore[call-overload]
                self.queue = fast  # type: ignore[assignment]

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        receivers = tuple(self.channel)  # a snapshot: buses may join or leave from other threads
        if len(receivers) == 2 and self._open and not self.receive_own_messages and not self.preserve_timestamps:
            self._hand_over(_copy(msg), receivers, timeout)  # the lock-step case: one copy to the other end
            return
        self._deliver(msg, timeout, owned=False)

    def send_owned(self, msg: can.Message, timeout: float | None = None) -> None:
        """`send`, handing `msg` itself to the first receiver instead of a copy of it (stamped,
        on this channel, is_rx): for a sender that never reads nor changes a frame once sent."""
        receivers = tuple(self.channel)
        if len(receivers) == 2 and self._open and not self.receive_own_messages and not self.preserve_timestamps:
            self._hand_over(msg, receivers, timeout)  # the lock-step case: the simulated robot's every frame
            return
        self._deliver(msg, timeout, owned=True)

    def _hand_over(self, frame: can.Message, receivers: tuple[Any, ...], timeout: float | None) -> None:
        """Stamp `frame` (ours to change) and put it into the queue of the one other bus on the channel."""
        other = receivers[1] if receivers[0] is self.queue else receivers[0]
        frame.timestamp = time.time()
        frame.channel = self.channel_id
        frame.is_rx = True
        try:
            other.put(frame, True, timeout)
        except queue.Full:  # a plain virtual bus with a bounded rx_queue_size
            raise can.CanOperationError("Could not send message to one or more recipients") from None

    def _deliver(self, msg: can.Message, timeout: float | None, *, owned: bool) -> None:
        """Any number of receivers (send and send_owned take the two-bus case to _hand_over)."""
        if not self._open:
            self._check_if_open()  # raises
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        own = self.queue
        receivers = tuple(self.channel)  # a snapshot: buses may join or leave from other threads
        source = msg
        channel = self.channel_id
        all_sent = True
        for bus_queue in receivers:
            if bus_queue is own and not self.receive_own_messages:
                continue
            if owned and bus_queue is not own:
                owned = False  # the first receiver gets the frame itself; any other one a copy
                copy = msg
                source = _copy(msg)  # the copies' source, no longer the frame handed over
            else:
                copy = _copy(source)
            copy.timestamp = timestamp
            copy.channel = channel
            copy.is_rx = bus_queue is not own
            try:
                bus_queue.put(copy, block=True, timeout=timeout)
            except queue.Full:  # a plain virtual bus with a bounded rx_queue_size
                all_sent = False
        if not all_sent:
            raise can.CanOperationError("Could not send message to one or more recipients")

    def recv(self, timeout: float | None = None) -> can.Message | None:
        # The polling case (timeout 0, no filters) without BusABC.recv's timing and filter
        # machinery: this is the lock-step loop's hot path.
        fast = self._fast
        if timeout == 0 and fast is not None and not self._filters:
            if not self._open:
                self._check_if_open()  # raises
            items = fast._items  # FrameQueue.pop_or_none without its call: every drain of both ends ends here
            if not items:
                return None
            try:
                return items.popleft()
            except IndexError:  # another reader took it in between
                return None
        return super().recv(timeout)


def open_virtual(channel: str, **kwargs: Any) -> can.BusABC:
    """A FastVirtualBus on `channel` (same channels as can.Bus(interface="virtual"))."""
    return FastVirtualBus(channel=channel, **kwargs)
