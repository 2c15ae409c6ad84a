"""The lock-step virtual bus (sim_bus.virtual_fast): what python-can's virtual bus guarantees, kept."""

from __future__ import annotations

import queue
import threading
import uuid

import can
import pytest

from sim_bus.virtual_fast import FastVirtualBus, FrameQueue


def _channel() -> str:
    return f"test-fast-{uuid.uuid4().hex[:8]}"


def test_frames_cross_to_a_plain_virtual_bus_and_back_as_python_can_delivers_them() -> None:
    channel = _channel()
    fast = FastVirtualBus(channel=channel)
    plain = can.Bus(interface="virtual", channel=channel)
    try:
        sent = can.Message(arbitration_id=0x123, data=b"\x01\x02\x03", is_extended_id=False, is_rx=False)
        fast.send(sent)
        got = plain.recv(timeout=1.0)
        assert got is not None and got is not sent
        assert (got.arbitration_id, bytes(got.data), got.dlc, got.is_extended_id) == (0x123, b"\x01\x02\x03", 3, False)
        assert got.is_rx and got.channel == channel and got.timestamp > 0
        assert isinstance(got.data, bytearray) and got.data is not sent.data
        sent.data[0] = 0xFF  # the sender reusing its buffer changes nothing received
        assert got.data[0] == 0x01

        plain.send(can.Message(arbitration_id=0x7FF, data=b"", is_extended_id=False))
        back = fast.recv(timeout=0)
        assert back is not None and back.arbitration_id == 0x7FF and back.dlc == 0 and back.is_rx
        assert fast.recv(timeout=0) is None  # drained: None at once
    finally:
        fast.shutdown()
        plain.shutdown()


def test_two_fast_buses_keep_order_and_own_messages_only_when_asked() -> None:
    channel = _channel()
    a = FastVirtualBus(channel=channel, receive_own_messages=True, preserve_timestamps=True)
    b = FastVirtualBus(channel=channel)
    try:
        for k in range(5):
            a.send(can.Message(arbitration_id=k, data=bytes([k]), is_extended_id=False, timestamp=10.0 + k))
        received = [b.recv(timeout=0) for _ in range(5)]
        assert [m.arbitration_id for m in received if m is not None] == [0, 1, 2, 3, 4]
        assert [m.timestamp for m in received if m is not None] == [10.0, 11.0, 12.0, 13.0, 14.0]
        own = a.recv(timeout=0)
        assert own is not None and own.arbitration_id == 0 and own.is_rx is False  # its own frame: not rx
        b.send(can.Message(arbitration_id=9, is_extended_id=False))
        assert b.recv(timeout=0) is None  # b does not hear itself
    finally:
        a.shutdown()
        b.shutdown()


def test_a_blocking_recv_wakes_on_a_frame_from_another_thread_and_times_out_without_one() -> None:
    channel = _channel()
    reader = FastVirtualBus(channel=channel)
    writer = can.Bus(interface="virtual", channel=channel)
    try:
        assert reader.recv(timeout=0.05) is None
        timer = threading.Timer(0.05, lambda: writer.send(can.Message(arbitration_id=0x42, is_extended_id=False)))
        timer.start()
        got = reader.recv(timeout=10.0)
        timer.join()
        assert got is not None and got.arbitration_id == 0x42
    finally:
        reader.shutdown()
        writer.shutdown()


def test_a_bounded_receive_queue_keeps_python_cans_queue_and_shutdown_leaves_the_channel() -> None:
    from can.interfaces.virtual import channels

    channel = _channel()
    bounded = FastVirtualBus(channel=channel, rx_queue_size=1)
    other = FastVirtualBus(channel=channel)
    try:
        assert not isinstance(bounded.queue, FrameQueue) and isinstance(other.queue, FrameQueue)
        other.send(can.Message(arbitration_id=1, is_extended_id=False))
        with pytest.raises(can.CanOperationError):  # the bounded queue is full
            other.send(can.Message(arbitration_id=2, is_extended_id=False), timeout=0.01)
        got = bounded.recv(timeout=0)
        assert got is not None and got.arbitration_id == 1
    finally:
        bounded.shutdown()
    other.shutdown()
    assert channel not in channels
    with pytest.raises(can.CanOperationError):
        other.recv(timeout=0)


def test_frame_queue_raises_empty_as_queue_queue_does() -> None:
    q = FrameQueue()
    for kwargs in ({"timeout": 0.02}, {"block": False}, {"timeout": 0.0}):
        with pytest.raises(queue.Empty):
            q.get(**kwargs)  # type: ignore[arg-type]
    q.put(can.Message(arbitration_id=5))
    assert q.qsize() == 1 and q.get(block=False).arbitration_id == 5 and q.empty()
    assert q.pop_or_none() is None


def test_send_owned_hands_the_frame_itself_to_one_receiver_and_copies_to_the_others() -> None:
    channel = _channel()
    sim = FastVirtualBus(channel=channel)
    daemon = FastVirtualBus(channel=channel)
    try:
        frame = can.Message(arbitration_id=0x9, data=b"\x05\x06", is_extended_id=False, is_rx=False)
        sim.send_owned(frame)
        got = daemon.recv(timeout=0)
        assert got is frame and got.is_rx and got.channel == channel and got.timestamp > 0
        watcher = can.Bus(interface="virtual", channel=channel)  # a third end: the others get copies
        try:
            second = can.Message(arbitration_id=0xA, data=b"\x07", is_extended_id=False)
            sim.send_owned(second)
            at_daemon, at_watcher = daemon.recv(timeout=0), watcher.recv(timeout=1.0)
            assert at_daemon is not None and at_watcher is not None
            assert {at_daemon is second, at_watcher is second} == {True, False}
            assert bytes(at_daemon.data) == bytes(at_watcher.data) == b"\x07"
            assert at_daemon.data is not at_watcher.data and at_watcher.is_rx and at_daemon.is_rx
        finally:
            watcher.shutdown()
    finally:
        sim.shutdown()
        daemon.shutdown()
