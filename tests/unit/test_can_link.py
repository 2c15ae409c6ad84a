"""CanPort's link boundary (drivers/can_port.py, drivers/can_link.py) with the exact exceptions seen
in the field (docs/drives.md §7): every one is a lost link, named, never raised
into the loop; the bus is rebuilt with backoff by the injected factory, inline or on a helper
thread that never blocks poll; error frames are read; a rebuilt bus counts as connected at its
first frame."""

from __future__ import annotations

import errno
import termios
import threading
import uuid
from collections.abc import Iterator

import can
import pytest
import serial

from drivers.can_link import Backoff, describe_error, read_error_frame
from drivers.can_port import CanPort
from sim_bus.can_adapter import FaultyAdapter, error_frame

FIELD_ERRORS: list[BaseException] = [
    can.CanOperationError("Failed to transmit: No buffer space available", errno.ENOBUFS),
    can.CanOperationError("Transmit buffer full"),
    can.CanOperationError("Error receiving: Network is down", errno.ENETDOWN),
    can.CanOperationError("Error receiving: No such device", errno.ENODEV),
    can.CanOperationError("Failed to transmit: No such device or address", errno.ENXIO),
    OSError(errno.ENODEV, "No such device"),
    OSError(errno.EAFNOSUPPORT, "Address family not supported by protocol"),
    BrokenPipeError(errno.EPIPE, "Broken pipe"),
    serial.SerialException("device reports readiness to read but returned no data "
                           "(device disconnected or multiple access on port?)"),
    serial.SerialException("write failed: [Errno 5] Input/output error"),
    serial.SerialTimeoutException("Write timeout"),
    OSError(errno.EIO, "Input/output error"),
    termios.error(errno.EIO, "Input/output error"),
    can.CanInitializationError("[Errno 2] could not open port /dev/ttyACM0: No such file or directory"),
]


class RaisingBus(can.BusABC):
    """A bus whose send or receive raises `error` (once armed), else behaves like an empty bus."""

    def __init__(self, error: BaseException | None = None, where: str = "send") -> None:
        self.error = error
        self.where = where
        self.sent = 0
        self.closed = False
        super().__init__(channel="raising")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self.error is not None and self.where == "send":
            raise self.error
        self.sent += 1

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if self.error is not None and self.where == "recv":
            raise self.error
        return None, False

    def shutdown(self) -> None:
        self.closed = True
        super().shutdown()


def _msg(can_id: int = 0x00D) -> can.Message:
    return can.Message(arbitration_id=can_id, data=b"\x00" * 8, is_extended_id=False)


@pytest.mark.parametrize("where", ["send", "recv"])
@pytest.mark.parametrize("error", FIELD_ERRORS, ids=lambda e: f"{type(e).__name__}-{e}"[:60])
def test_every_field_error_is_a_lost_link_named_and_never_raised(error: BaseException, where: str) -> None:
    bus = RaisingBus(error, where)
    fresh = RaisingBus()
    port = CanPort(bus, bus_factory=lambda: fresh, threaded_rebuild=False, name="CAN test")
    port.poll(1.0)
    assert port.send(_msg()) is False or where == "recv"
    link = port.link_status()
    assert link.state == "lost" and link.losses == 1
    assert link.error.startswith(("send of 0x00D: ", "receive: ")) and type(error).__name__ in link.error
    assert bus.closed  # the failed bus is shut down: nothing queued in it goes out later
    assert port.send(_msg()) is False and port.counters()["link_down_drops"] >= 1
    port.poll(1.1)
    assert port.link_status().state == "lost"  # the first attempt is due 0.2 s after the loss
    port.poll(1.2)
    assert port.link_status().state == "reconnecting" and port.bus is fresh  # nothing heard on it yet
    assert port.send(_msg()) is True and fresh.sent == 1  # zero and disable may go out again
    port.close()


def test_describe_error_names_the_errno() -> None:
    assert describe_error("send", FIELD_ERRORS[0]).endswith("[Error Code 105] (ENOBUFS)")
    assert describe_error("send", FIELD_ERRORS[1]).endswith("Transmit buffer full (transmit queue full)")
    assert "(EIO)" in describe_error("flush", FIELD_ERRORS[12])  # termios.error is not an OSError
    wrapped = can.CanOperationError("Could not read from serial device")
    wrapped.__cause__ = OSError(errno.EIO, "Input/output error")
    assert describe_error("receive", wrapped).endswith("(EIO)")


@pytest.mark.parametrize(("kind", "fails"), [("bus-off", True), ("error-passive", True), ("restarted", False)])
def test_error_frames_are_read_from_their_class_bits(kind: str, fails: bool) -> None:
    event = read_error_frame(error_frame(kind))  # type: ignore[arg-type]
    assert event.kind == kind and event.fails_link is fails


def test_backoff_starts_at_0_2_s_doubles_to_2_s_and_resets() -> None:
    b = Backoff()
    assert [b.take() for _ in range(7)] == [0.2, 0.4, 0.8, 1.6, 2.0, 2.0, 2.0]
    b.reset()
    assert b.take() == 0.2


@pytest.fixture
def channel() -> str:
    return f"test-can-link-{uuid.uuid4().hex}"


@pytest.fixture
def peer(channel: str) -> Iterator[can.BusABC]:
    bus = can.Bus(interface="virtual", channel=channel)
    yield bus
    bus.shutdown()


def test_the_link_is_reconnecting_until_the_rebuilt_bus_carries_a_frame(channel: str, peer: can.BusABC) -> None:
    adapter = FaultyAdapter(channel)
    port = CanPort(adapter.open(), bus_factory=adapter.open, threaded_rebuild=False)
    adapter.unplug()
    port.poll(0.0)
    assert port.link_status().state == "lost" and "ENODEV" in port.link_status().error
    port.poll(0.2)  # the attempt fails: the adapter is still gone
    st = port.link_status()
    assert st.state == "reconnecting" and st.error == "rebuild: OSError: [Errno 19] No such device (ENODEV)"
    adapter.replug()
    port.poll(0.61)  # the next attempt, 0.4 s after the failed one
    assert port.link_status().state == "reconnecting"  # a bus again, nothing heard yet
    peer.send(_msg(0x001))
    port.poll(0.62)
    st = port.link_status()
    assert (st.state, st.losses, st.reconnects) == ("connected", 1, 1)
    port.close()


def test_bus_off_and_restart_are_counted_and_only_bus_off_fails_the_link(channel: str) -> None:
    adapter = FaultyAdapter(channel)
    port = CanPort(adapter.open(), bus_factory=adapter.open, threaded_rebuild=False)
    adapter.error_frame("restarted")
    port.poll(0.0)
    assert port.link_status().state == "connected" and port.link_status().restarts == 1
    adapter.error_frame("bus-off")
    port.poll(0.01)
    st = port.link_status()
    assert st.state == "lost" and st.bus_offs == 1 and st.error == "bus-off (error frame CAN_ERR_BUSOFF)"
    port.close()


def test_silence_longer_than_the_timeout_is_a_lost_link_timed_from_the_first_frame(
    channel: str, peer: can.BusABC
) -> None:
    adapter = FaultyAdapter(channel)
    port = CanPort(adapter.open(), bus_factory=adapter.open, threaded_rebuild=False, silence_timeout_s=1.0)
    port.poll(0.0)
    port.poll(5.0)
    assert port.link_status().state == "connected"  # nothing heard yet: nothing to miss
    peer.send(_msg(0x001))
    port.poll(5.0)
    port.poll(5.9)
    assert port.link_status().state == "connected"
    port.poll(6.01)
    st = port.link_status()
    assert st.state == "lost" and st.error == "receive: no frame for 1.01 s (limit 1.00 s)"
    port.poll(6.21)  # rebuilt, nothing heard
    port.poll(7.0)
    assert port.link_status().state == "reconnecting"
    port.poll(7.3)  # quiet for 1 s without failing (drives that talk only once configured): connected
    st = port.link_status()
    assert (st.state, st.reconnects) == ("connected", 1)
    port.poll(20.0)  # and its silence is timed from its first frame
    assert port.link_status().state == "connected"
    port.close()


def test_a_threaded_rebuild_that_blocks_never_blocks_poll_and_hands_the_bus_over(channel: str) -> None:
    release = threading.Event()
    entered = threading.Event()
    fresh = RaisingBus()

    def slow_factory() -> can.BusABC:
        entered.set()
        assert release.wait(5.0)
        return fresh

    bus = RaisingBus(can.CanOperationError("Error receiving: Network is down", errno.ENETDOWN), "recv")
    port = CanPort(bus, bus_factory=slow_factory, threaded_rebuild=True)
    port.poll(0.0)
    port.poll(0.2)  # starts the attempt on a helper thread and returns at once
    assert entered.wait(2.0)
    for k in range(10):
        port.poll(0.21 + 0.01 * k)  # the factory is still blocked: poll returns, the link waits
        assert port.link_status().state == "reconnecting"
    assert port.send(_msg()) is False
    release.set()
    for _ in range(200):
        port.poll(0.5)
        if port.bus is fresh:
            break
        threading.Event().wait(0.01)
    assert port.bus is fresh and port.send(_msg()) is True
    port.close()


def test_closing_while_a_rebuild_runs_shuts_the_late_bus_down() -> None:
    release = threading.Event()
    late = RaisingBus()
    bus = RaisingBus(can.CanOperationError("Error receiving: No such device", errno.ENODEV), "recv")

    def factory() -> can.BusABC:
        release.wait(5.0)
        return late

    port = CanPort(bus, bus_factory=factory, threaded_rebuild=True)
    port.poll(0.0)
    port.poll(0.2)
    release.set()
    port.close()
    assert late.closed


def test_a_wedged_rebuild_is_given_up_after_10_s_and_its_late_bus_shut_down() -> None:
    release = threading.Event()
    late, fresh = RaisingBus(), RaisingBus()
    buses = [late, fresh]

    def factory() -> can.BusABC:
        bus = buses.pop(0)
        if bus is late:
            release.wait(5.0)  # a gateway that accepted the connection but never answers
        return bus

    port = CanPort(RaisingBus(can.CanOperationError("x"), "recv"), bus_factory=factory, threaded_rebuild=True)
    port.poll(0.0)
    port.poll(0.2)  # the first attempt starts and hangs
    port.poll(10.1)
    assert port.link_status().error == "receive: CanOperationError: x"  # 9.9 s: still waiting for it
    port.poll(10.3)
    st = port.link_status()
    assert st.state == "reconnecting" and st.error == "rebuild: TimeoutError: no bus after 10 s"
    release.set()
    for _ in range(200):
        if late.closed:
            break
        threading.Event().wait(0.01)
    assert late.closed  # returned after it was given up: shut down, never used
    port.poll(10.8)  # the next attempt, 0.4 s later
    for _ in range(200):
        port.poll(10.8)
        if port.bus is fresh:
            break
        threading.Event().wait(0.01)
    assert port.bus is fresh
    port.close()
