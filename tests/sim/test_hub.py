"""The socketcand hub in real time: python-can's stock client, raw TCP, faults, garbage, shutdown."""

from __future__ import annotations

import json
import socket
import time
from collections.abc import Iterator
from typing import Any

import can
import pytest

from sim_bus.hub import fault_command
from sim_bus.robot import SimParams
from sim_bus.runner import SimServer
from sim_bus.socketcand import format_frame, parse_send
from tests.sim.conftest import ENCODER, HEARTBEAT, closed_loop, estimates_of, input_vel


@pytest.fixture
def server() -> Iterator[SimServer]:
    srv = SimServer(SimParams(watchdog_timeout_s=0.0)).start()
    try:
        yield srv
    finally:
        srv.close()


@pytest.fixture
def connect(server: SimServer) -> Iterator[Any]:
    buses: list[can.BusABC] = []

    def make() -> can.BusABC:
        bus = can.Bus(interface="socketcand", host="127.0.0.1", port=server.port, channel="can0")
        buses.append(bus)
        return bus

    yield make
    for bus in buses:
        bus.shutdown()


def collect(bus: can.BusABC, duration_s: float) -> list[can.Message]:
    out: list[can.Message] = []
    deadline = time.monotonic() + duration_s
    while (left := deadline - time.monotonic()) > 0.0:
        m = bus.recv(min(left, 0.05))
        if m is not None:
            out.append(m)
    return out


def ids(msgs: list[can.Message]) -> set[int]:
    return {m.arbitration_id for m in msgs}


class RawClient:
    """A hand-driven TCP client of the hub."""

    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=2.0)
        self.buf = b""

    def read_message(self) -> str:
        while b">" not in self.buf:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise EOFError
            self.buf += chunk
        end = self.buf.index(b">")
        msg, self.buf = self.buf[: end + 1].decode(), self.buf[end + 1 :]
        return msg.strip()

    def send(self, text: str | bytes) -> None:
        self.sock.sendall(text.encode() if isinstance(text, str) else text)

    def handshake(self) -> None:
        assert self.read_message() == "< hi >"
        self.send("< open can0 >")
        assert self.read_message() == "< ok >"
        self.send("< rawmode >")
        assert self.read_message() == "< ok >"

    def close(self) -> None:
        self.sock.close()


def test_two_clients_and_an_observer_see_each_others_and_the_devices_frames(server: SimServer, connect: Any) -> None:
    a, b, observer = connect(), connect(), connect()
    a.send(closed_loop(0))
    a.send(input_vel(0, 1.5))
    b.send(closed_loop(1))
    b.send(can.Message(arbitration_id=0x123, data=b"\x01\x02\x03", is_extended_id=False))
    b.send(can.Message(arbitration_id=0x1ABCDEF0, data=b"", is_extended_id=True))
    seen_by_obs = collect(observer, 0.6)
    seen_by_a, seen_by_b = collect(a, 0.1), collect(b, 0.1)
    device_ids = {0x001, 0x009, 0x021, 0x029}
    assert device_ids | {0x007, 0x00D, 0x027, 0x123, 0x1ABCDEF0} <= ids(seen_by_obs)
    assert {0x027, 0x123, 0x1ABCDEF0} <= ids(seen_by_a) and not {0x007, 0x00D} & ids(seen_by_a)
    assert {0x007, 0x00D} <= ids(seen_by_b) and not {0x027, 0x123} & ids(seen_by_b)
    assert device_ids <= ids(seen_by_a) and device_ids <= ids(seen_by_b)
    b_frame = next(m for m in seen_by_obs if m.arbitration_id == 0x123)
    assert bytes(b_frame.data) == b"\x01\x02\x03" and not b_frame.is_extended_id
    ext = next(m for m in seen_by_obs if m.arbitration_id == 0x1ABCDEF0)
    assert ext.is_extended_id and bytes(ext.data) == b""
    # The right axis obeyed A's frames: the last estimate says 1.5 rev/s (no lag).
    last = [m for m in seen_by_obs if m.arbitration_id == 0x009][-1]
    assert estimates_of(last)[1] == 1.5
    assert server.hub.counters()["clients_active"] == 3


def test_device_frames_through_the_hub_decode_with_the_odrive_dbc(server: SimServer, connect: Any, dbc: Any) -> None:
    observer = connect()
    got = [m for m in collect(observer, 0.25) if m.arbitration_id & 0x1F in (HEARTBEAT, ENCODER)]
    assert got
    for m in got:
        decoded = dbc.decode_message(m.arbitration_id, m.data)
        assert decoded  # raises on a length/layout mismatch


def test_bad_input_is_skipped_and_counted_and_the_session_lives_on(server: SimServer, connect: Any) -> None:
    observer = connect()
    raw = RawClient(server.port)
    try:
        raw.handshake()
        bad = [
            "hello there ",  # garbage outside brackets
            "< send 007 9 8 0 0 0 0 0 0 0 0 >",  # length > 8
            "< send 800 1 0 >",  # 11-bit id out of range
            "< send 007 1 100 >",  # byte > 0xFF
            "< send 007 2 1 >",  # length and bytes disagree
            "< send zz 0 >",  # id not hex
            "< send 007 >",  # no length
            "< bogus command >",  # unknown command
            "<>",  # empty
        ]
        raw.send("".join(bad))
        raw.send(b"\xff\xfe< send 7 1 \xc3 >")  # non-ASCII
        raw.send("< send 007 4 8 0 0 0 >")  # a good frame after all that: Set_Axis_State 8
        deadline = time.monotonic() + 2.0
        while not server.robot.axes["right"].armed and time.monotonic() < deadline:
            time.sleep(0.01)
        assert server.robot.axes["right"].armed
        seen = collect(observer, 0.2)
        from_raw = [m for m in seen if m.arbitration_id in (0x007, 0x800, 0x000)]
        assert [bytes(m.data) for m in from_raw] == [b"\x08\x00\x00\x00"]  # only the good one got through
        assert raw.read_message().startswith("< frame ")  # the session still gets frames
        c = server.hub.counters()
        assert c["bad_input"] >= len(bad) + 1 and c["unknown_commands"] == 1
    finally:
        raw.close()


def test_a_client_vanishing_mid_message_leaves_the_others_served(server: SimServer, connect: Any) -> None:
    observer = connect()
    raw = RawClient(server.port)
    raw.handshake()
    raw.send("< send 007 4 8 0")  # half a frame, then gone
    raw.close()
    deadline = time.monotonic() + 2.0
    while server.hub.client_count > 1 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert server.hub.client_count == 1
    assert {0x009, 0x029} <= ids(collect(observer, 0.1))
    assert not server.robot.axes["right"].armed  # the half frame was never relayed


def test_open_of_an_unknown_channel_is_refused_with_an_error(server: SimServer) -> None:
    raw = RawClient(server.port)
    try:
        assert raw.read_message() == "< hi >"
        raw.send("< open vcan9 >")
        assert raw.read_message().startswith("< error ")
        raw.send("< send 007 4 8 0 0 0 >")  # not in raw mode: refused, not relayed
        assert raw.read_message().startswith("< error ")
        raw.send("< echo >")
        assert raw.read_message() == "< echo >"
    finally:
        raw.close()
    assert not server.robot.axes["right"].armed


def test_wmrsim_fault_command_switches_faults_from_another_connection(server: SimServer, connect: Any) -> None:
    observer = connect()
    host, port = server.address
    assert fault_command(host, port, "fault silence right") == "ok"
    assert server.robot.faults.silence == frozenset({"right"})
    collect(observer, 0.3)  # let frames already on their way pass (slow on a loaded machine)
    seen = collect(observer, 0.2)
    assert 0x029 in ids(seen) and not {0x001, 0x009} & ids(seen)
    with pytest.raises(RuntimeError, match="drop_fraction"):
        fault_command(host, port, "fault drop_fraction 2")
    assert fault_command(host, port, "fault drop_fraction 0.25") == "ok"
    reply = fault_command(host, port, "faults")
    assert json.loads(reply[2:])["drop_fraction"] == 0.25
    assert fault_command(host, port, "clear") == "ok"
    assert server.robot.faults.snapshot()["silence"] == [] and server.robot.faults.drop_fraction == 0.0
    with pytest.raises(RuntimeError):
        fault_command(host, port, "fault")


def test_bus_stopped_through_the_hub_also_stops_client_to_client_frames(server: SimServer, connect: Any) -> None:
    a, observer = connect(), connect()
    server.robot.faults.bus_stopped = True
    collect(observer, 0.3)  # frames already on their way (slow on a loaded machine)
    a.send(can.Message(arbitration_id=0x123, data=b"\x01", is_extended_id=False))
    assert collect(observer, 0.2) == []
    assert server.hub.counters()["dropped_bus_stopped"] == 1


def test_close_ends_every_session_thread_and_socket() -> None:
    srv = SimServer(SimParams()).start()
    raw = RawClient(srv.port)
    try:
        raw.handshake()
        srv.close()
        with pytest.raises((EOFError, OSError)):
            while True:  # frames already sent may still be buffered; then EOF
                raw.read_message()
        with pytest.raises(OSError):
            socket.create_connection(("127.0.0.1", srv.port), timeout=0.5).close()
    finally:
        raw.close()
        srv.close()  # idempotent
    # The autouse fixture checks that no hub or runner thread is left.


def test_frame_text_matches_what_python_cans_client_parses() -> None:
    from can.interfaces.socketcand.socketcand import convert_ascii_message_to_can_message

    for msg in (
        can.Message(timestamp=12.5, arbitration_id=0x02D, data=bytes(range(8)), is_extended_id=False),
        can.Message(timestamp=1.000001, arbitration_id=0x1ABCDEF0, data=b"", is_extended_id=True),
    ):
        text = format_frame(msg)
        back = convert_ascii_message_to_can_message(text)
        assert back is not None
        assert (back.arbitration_id, bytes(back.data), back.is_extended_id) == (
            msg.arbitration_id,
            bytes(msg.data),
            msg.is_extended_id,
        )
        assert back.timestamp == pytest.approx(msg.timestamp, abs=1e-6)


def test_send_text_as_python_can_writes_it_parses_back() -> None:
    from can.interfaces.socketcand.socketcand import convert_can_message_to_ascii_message

    msg = can.Message(arbitration_id=0x02D, data=bytes([0, 1, 0xFF, 0x10]), is_extended_id=False)
    text = convert_can_message_to_ascii_message(msg)  # "< send 02D 4 0 1 ff 10 >"
    parsed = parse_send(text.strip("<> ").split()[1:])
    got = (parsed.arbitration_id, bytes(parsed.data), parsed.is_extended_id)
    assert got == (0x02D, bytes([0, 1, 0xFF, 0x10]), False)
