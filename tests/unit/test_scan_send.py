"""The scan's sending edge: every frame sent is recorded as Tx, and a full transmit queue is waited out."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import can
import pytest

from wmr_drive.tools.scan import can_scan
from wmr_drive.tools.scan.can_scan import FrameRecorder, ScanBusError, ScanNetwork


class RefusingBus(can.BusABC):
    """Refuses the first `refusals` frames as SocketCAN does with its transmit queue full (ENOBUFS)."""

    def __init__(self, refusals: int) -> None:
        self.refusals = refusals
        self.sent: list[can.Message] = []
        super().__init__(channel="refusing")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self.refusals > 0:
            self.refusals -= 1
            raise can.CanOperationError("Failed to transmit: No buffer space available", 105)
        self.sent.append(msg)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return None, False


class Log(can.Listener):
    def __init__(self) -> None:
        self.frames: list[can.Message] = []

    def on_message_received(self, msg: can.Message) -> None:
        self.frames.append(msg)


def _network(bus: can.BusABC) -> tuple[ScanNetwork, Log]:
    log = Log()
    return ScanNetwork(bus, FrameRecorder(log)), log


@pytest.fixture
def refusing() -> Iterator[list[RefusingBus]]:
    buses: list[RefusingBus] = []
    yield buses
    for bus in buses:
        bus.shutdown()


def test_a_refused_frame_is_sent_once_the_queue_has_room_and_logged_as_tx(refusing: list[RefusingBus]) -> None:
    bus = RefusingBus(refusals=3)
    refusing.append(bus)
    network, log = _network(bus)
    network.send_message(0x605, can_scan.SDO_UPLOAD_1000)
    network.send_message(0x020, b"", remote=True)
    assert [(m.arbitration_id, m.is_remote_frame) for m in bus.sent] == [(0x605, False), (0x020, True)]
    assert [(m.arbitration_id, m.is_rx) for m in log.frames] == [(0x605, False), (0x020, False)]
    assert [m.arbitration_id for m in network.sent] == [0x605, 0x020] and bus.refusals == 0


def test_a_bus_that_keeps_refusing_is_a_scan_bus_error(monkeypatch: pytest.MonkeyPatch,
                                                       refusing: list[RefusingBus]) -> None:
    monkeypatch.setattr(can_scan, "SEND_RETRY_S", 0.0)
    refusing.append(RefusingBus(refusals=10**6))
    network, log = _network(refusing[0])
    with pytest.raises(ScanBusError, match="0x605"):
        network.send_message(0x605, can_scan.SDO_UPLOAD_1000)
    assert log.frames == [] and network.sent == []


def test_the_scan_bus_error_names_a_bus_that_cannot_be_opened() -> None:
    kwargs: dict[str, Any] = {"interface": "no-such-interface", "channel": "x"}
    with pytest.raises(ScanBusError, match=r"--bus: cannot open CAN bus .*no-such-interface"):
        can_scan.open_bus(kwargs, "--bus")
