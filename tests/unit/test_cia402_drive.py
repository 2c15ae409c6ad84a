"""The CiA 402 driver against a scripted drive on a virtual bus: golden frames of bring-up and of one cycle.

The test plays the drive by hand (no emulator): it answers each SDO request, feeds statuswords
and feedback as TPDOs, and checks every frame the driver sends, byte for byte.
"""

from __future__ import annotations

import math
import struct
import uuid
from collections.abc import Iterator
from pathlib import Path

import can
import pytest

from drivers.base import DriveError
from drivers.can_port import CanPort
from drivers.cia402 import DEFAULT_EDS_PATH, Cia402Drive

NODE = 3
SDO_RX, SDO_TX, RPDO1, TPDO1, TPDO2, EMCY, HEARTBEAT = 0x603, 0x583, 0x203, 0x183, 0x283, 0x083, 0x703
SYNC, MASTER_HEARTBEAT = 0x080, 0x77F
SOD, READY, SWITCHED_ON, ENABLED, FAULT = 0x0240, 0x0231, 0x0233, 0x0237, 0x0208  # statuswords

# Node 3, csv, heartbeat 100 ms, consumer of node 127 at 250 ms, the generic EDS. Hand-derived:
# expedited download command 0x23 (4 bytes), 0x2B (2), 0x2F (1); index LE, subindex, value LE.
GOLDEN_BRING_UP = [
    (0x000, "80 03"),                     # NMT enter pre-operational, node 3
    (SDO_RX, "23 00 14 01 03 02 00 80"),  # 0x1400:01 = 0x80000203: RPDO1 invalid while mapping
    (SDO_RX, "2f 00 16 00 00 00 00 00"),  # 0x1600:00 = 0
    (SDO_RX, "23 00 16 01 10 00 40 60"),  # 0x1600:01 = 0x60400010 controlword, 16 bits
    (SDO_RX, "23 00 16 02 20 00 ff 60"),  # 0x1600:02 = 0x60FF0020 target velocity, 32 bits
    (SDO_RX, "2f 00 16 00 02 00 00 00"),  # 0x1600:00 = 2
    (SDO_RX, "2f 00 14 02 ff 00 00 00"),  # 0x1400:02 = 255 asynchronous
    (SDO_RX, "23 00 14 01 03 02 00 00"),  # 0x1400:01 = 0x203 valid
    (SDO_RX, "23 00 18 01 83 01 00 c0"),  # 0x1800:01 = 0xC0000183: TPDO1 invalid, no RTR
    (SDO_RX, "2f 00 1a 00 00 00 00 00"),  # 0x1A00:00 = 0
    (SDO_RX, "23 00 1a 01 10 00 41 60"),  # 0x1A00:01 = 0x60410010 statusword
    (SDO_RX, "23 00 1a 02 08 00 61 60"),  # 0x1A00:02 = 0x60610008 modes of operation display
    (SDO_RX, "2f 00 1a 00 02 00 00 00"),  # 0x1A00:00 = 2
    (SDO_RX, "2f 00 18 02 01 00 00 00"),  # 0x1800:02 = 1: every SYNC
    (SDO_RX, "23 00 18 01 83 01 00 40"),  # 0x1800:01 = 0x40000183 valid, no RTR
    (SDO_RX, "23 01 18 01 83 02 00 c0"),  # 0x1801:01 = 0xC0000283: TPDO2 invalid
    (SDO_RX, "2f 01 1a 00 00 00 00 00"),  # 0x1A01:00 = 0
    (SDO_RX, "23 01 1a 01 20 00 64 60"),  # 0x1A01:01 = 0x60640020 position actual
    (SDO_RX, "23 01 1a 02 20 00 6c 60"),  # 0x1A01:02 = 0x606C0020 velocity actual
    (SDO_RX, "2f 01 1a 00 02 00 00 00"),  # 0x1A01:00 = 2
    (SDO_RX, "2f 01 18 02 01 00 00 00"),  # 0x1801:02 = 1
    (SDO_RX, "23 01 18 01 83 02 00 40"),  # 0x1801:01 = 0x40000283 valid
    (SDO_RX, "23 01 14 01 03 03 00 80"),  # 0x1401:01 = 0x80000303: RPDO2 off (the EDS lists it)
    (SDO_RX, "2f 60 60 00 09 00 00 00"),  # 0x6060 = 9 cyclic synchronous velocity
    (SDO_RX, "2b 5a 60 00 02 00 00 00"),  # 0x605A = 2 quick stop option (i16)
    (SDO_RX, "2b 17 10 00 64 00 00 00"),  # 0x1017 = 100 ms producer heartbeat (u16)
    (SDO_RX, "23 16 10 01 fa 00 7f 00"),  # 0x1016:01 = 127 << 16 | 250 ms consumer
    (SDO_RX, "40 3f 60 00 00 00 00 00"),  # read 0x603F error code
    (SDO_RX, "40 41 60 00 00 00 00 00"),  # read 0x6041 statusword
    (0x000, "01 03"),                     # NMT start node 3
    (SDO_RX, "2b 07 60 00 03 00 00 00"),  # 0x6007 = 3: quick stop on a lost connection (after start)
]


class Rig:
    """The driver on a CanPort, and the test's end of the same virtual bus (the drive)."""

    def __init__(self, **kwargs: object) -> None:
        channel = f"cia402-unit-{uuid.uuid4().hex}"
        self.wire = can.Bus(interface="virtual", channel=channel)
        self.port = CanPort(can.Bus(interface="virtual", channel=channel))
        self.drive = Cia402Drive("right", self.port, NODE, **kwargs)  # type: ignore[arg-type]
        self.t_s = 0.0

    def close(self) -> None:
        self.port.close()
        self.wire.shutdown()

    def take(self) -> list[tuple[int, str]]:
        out = []
        while (msg := self.wire.recv(0)) is not None:
            out.append((msg.arbitration_id, bytes(msg.data).hex(" ")))
        return out

    def send(self, can_id: int, data: bytes) -> None:
        self.wire.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))

    def cycle(self, wheel_speed_rad_s: float = 0.0) -> None:
        """One control cycle as the core runs it: poll, write, end of cycle; then 10 ms pass."""
        self.port.poll(self.t_s)
        self.drive.set_wheel_speed(wheel_speed_rad_s, self.t_s)
        self.port.end_cycle(self.t_s)
        self.t_s = round(self.t_s + 0.01, 6)

    def answer_sdo(self, request: str, *, statusword: int = SOD, error_code: int = 0) -> None:
        """Acknowledge a download; answer an upload of 0x6041 / 0x603F with a 2-byte value."""
        data = bytes.fromhex(request)
        if data[0] == 0x40:
            value = statusword if data[1:3] == b"\x41\x60" else error_code
            self.send(SDO_TX, bytes([0x4B]) + data[1:4] + struct.pack("<H", value) + b"\x00\x00")
        else:
            self.send(SDO_TX, bytes([0x60]) + data[1:4] + bytes(4))

    def bring_up(self, *, statusword: int = SOD, error_code: int = 0) -> list[tuple[int, str]]:
        """request_enable, then answer every SDO request; returns the NMT and SDO frames in order."""
        self.drive.request_enable(self.t_s)
        seen: list[tuple[int, str]] = []
        for _ in range(100):
            frames = [f for f in self.take() if f[0] in (0x000, SDO_RX)]
            seen += frames
            for can_id, request in frames:
                if can_id == SDO_RX:
                    self.answer_sdo(request, statusword=statusword, error_code=error_code)
            if self.drive.bring_up_done:
                break
            self.cycle()
        return seen

    def tpdo_status(self, statusword: int, mode: int = 9) -> None:
        self.send(TPDO1, struct.pack("<Hb", statusword, mode))

    def tpdo_feedback(self, position: int, velocity: int) -> None:
        self.send(TPDO2, struct.pack("<ii", position, velocity))

    def rpdos(self, frames: list[tuple[int, str]]) -> list[str]:
        return [data for can_id, data in frames if can_id == RPDO1]

    def enable(self) -> None:
        """Bring up, then answer each controlword with the next state's statusword until armed."""
        self.bring_up()
        next_state = {"06": READY, "07": SWITCHED_ON, "0f": ENABLED}
        for _ in range(10):
            self.cycle()
            sent = self.rpdos(self.take())
            if sent:
                self.tpdo_status(next_state.get(sent[-1][:2], SOD))
                self.tpdo_feedback(0, 0)
            if self.drive.status().armed:
                return
        raise AssertionError(f"never armed: {self.drive.status()}")


@pytest.fixture
def rig() -> Iterator[Rig]:
    r = Rig()
    yield r
    r.close()


def test_bring_up_sends_nmt_and_sdo_writes_in_the_golden_order_one_request_in_flight(rig: Rig) -> None:
    seen = rig.bring_up()
    assert seen == GOLDEN_BRING_UP
    assert rig.drive.status().state == "SWITCH_ON_DISABLED"  # from the 0x6041 read


def test_no_request_goes_out_before_the_previous_answer(rig: Rig) -> None:
    rig.drive.request_enable(0.0)
    first = [f for f in rig.take() if f[0] in (0x000, SDO_RX)]
    assert first == GOLDEN_BRING_UP[:2]  # NMT needs no answer; then one SDO request, and it waits
    rig.cycle()
    rig.cycle()
    assert [f for f in rig.take() if f[0] == SDO_RX] == []


def test_controlwords_step_one_transition_per_cycle_to_operation_enabled(rig: Rig) -> None:
    rig.bring_up()
    sent: list[str] = []
    replies = {"06": READY, "07": SWITCHED_ON, "0f": ENABLED}
    for _ in range(5):
        rig.cycle()
        frames = rig.take()
        words = rig.rpdos(frames)
        sent += words
        assert [f for f in frames if f[0] == SYNC] == [(SYNC, "")]  # one SYNC per cycle, after the RPDO
        assert frames.index((SYNC, "")) > frames.index((RPDO1, words[-1]))
        rig.tpdo_status(replies[words[-1][:2]])
        rig.tpdo_feedback(0, 0)
    # shutdown 0x06, switch on 0x07, enable operation 0x0F (held); target 0 until armed.
    assert sent == ["06 00 00 00 00 00", "07 00 00 00 00 00", "0f 00 00 00 00 00",
                    "0f 00 00 00 00 00", "0f 00 00 00 00 00"]
    assert rig.drive.status().armed
    assert rig.drive.status().state == "OPERATION_ENABLED"


def test_one_cycle_writes_the_target_in_counts_per_second_then_sync_and_decodes_the_tpdos(rig: Rig) -> None:
    rig.enable()
    rig.take()
    rig.cycle(1.0)
    frames = rig.take()
    # 1 rad/s * 4096 counts/rev * gear 1 / 2π = 651.9 -> 652 = 0x028C.
    assert rig.rpdos(frames) == ["0f 00 8c 02 00 00"]
    assert frames[-1] == (SYNC, "")
    rig.tpdo_status(ENABLED)
    rig.tpdo_feedback(1000, 652)  # origin: the previous reading was 0, so +1000 counts
    rig.cycle(1.0)
    fb = rig.drive.feedback()
    assert fb is not None
    assert fb.angle_rad == pytest.approx(1000 * 2 * math.pi / 4096)  # 1.534 rad
    assert fb.speed_rad_s == pytest.approx(652 * 2 * math.pi / 4096)  # 1.0001 rad/s
    assert fb.stamp_s == pytest.approx(rig.t_s - 0.01)


def test_gear_and_direction_scale_and_mirror_target_and_feedback() -> None:
    r = Rig(gear_ratio=10.0, direction=-1, counts_per_rev=1000)
    try:
        r.enable()
        r.take()
        r.cycle(2.0)
        # 2 rad/s * 1000 * 10 * (-1) / 2π = -3183.1 -> -3183 = 0xFFFFF391.
        assert r.rpdos(r.take()) == ["0f 00 91 f3 ff ff"]
        r.tpdo_feedback(-10000, -3183)
        r.cycle(2.0)
        fb = r.drive.feedback()
        assert fb is not None
        # -10000 counts / 1000 / 10 * 2π * (-1) = +2π rad: one forward wheel turn.
        assert fb.angle_rad == pytest.approx(2 * math.pi)
        assert fb.speed_rad_s == pytest.approx(3183 * 2 * math.pi / 10000)
    finally:
        r.close()


def test_position_wraps_around_the_int32_range_without_a_jump(rig: Rig) -> None:
    rig.enable()
    rig.tpdo_feedback(2**31 - 100, 0)
    rig.cycle()
    before = rig.drive.feedback()
    rig.tpdo_feedback(-(2**31) + 100, 0)  # +200 counts across the wrap
    rig.cycle()
    after = rig.drive.feedback()
    assert before is not None and after is not None
    assert after.angle_rad - before.angle_rad == pytest.approx(200 * 2 * math.pi / 4096)


def test_master_heartbeat_every_50_ms_and_sync_every_cycle(rig: Rig) -> None:
    for _ in range(10):  # 0.00 .. 0.09 s
        rig.cycle()
    frames = rig.take()
    assert frames.count((SYNC, "")) == 10
    assert frames.count((MASTER_HEARTBEAT, "05")) == 2  # at 0.00 and 0.05 s


def test_disable_sends_quick_stop_then_disable_voltage_at_once(rig: Rig) -> None:
    rig.enable()
    rig.take()
    rig.drive.disable(rig.t_s)
    assert rig.rpdos(rig.take()) == ["02 00 00 00 00 00", "00 00 00 00 00 00"]
    assert not rig.drive.status().armed
    rig.tpdo_status(SOD)
    rig.cycle(5.0)  # speeds asked for while disabled never reach the drive
    assert rig.rpdos(rig.take()) == ["00 00 00 00 00 00"]


def test_emcy_is_an_error_naming_node_and_code_and_only_request_enable_resets_the_fault(rig: Rig) -> None:
    rig.enable()
    rig.send(EMCY, bytes.fromhex("10 23 03 00 00 00 00 00"))
    rig.tpdo_status(FAULT)
    rig.cycle()
    st = rig.drive.status()
    assert not st.armed
    assert st.error_code == 0x2310
    assert st.error_text == "node 3: EMCY 0x2310 (continuous over current), error register 0x03"
    assert st.state == "FAULT"
    for _ in range(3):  # no reset by itself
        rig.tpdo_status(FAULT)
        rig.cycle()
    assert set(rig.rpdos(rig.take())) == {"00 00 00 00 00 00"}
    rig.drive.request_enable(rig.t_s)  # the reset command
    words = []
    for _ in range(3):
        rig.tpdo_status(FAULT)
        rig.cycle()
        words += rig.rpdos(rig.take())
    assert words == ["80 00 00 00 00 00", "00 00 00 00 00 00", "00 00 00 00 00 00"]  # one rising edge
    rig.tpdo_status(SOD)  # the drive left FAULT: the latched EMCY is cleared
    rig.cycle()
    assert rig.drive.status().error_code == 0
    assert rig.rpdos(rig.take()) == ["06 00 00 00 00 00"]  # and it climbs toward enabled again


def test_a_fault_statusword_without_emcy_is_still_an_error(rig: Rig) -> None:
    rig.enable()
    rig.tpdo_status(FAULT)
    rig.cycle()
    st = rig.drive.status()
    assert not st.armed and st.state == "FAULT"
    assert st.error_code == 0x1000
    assert "node 3: FAULT (statusword 0x0208), no EMCY received" in st.error_text


def test_fault_found_at_bring_up_reports_the_error_code_read_from_0x603f(rig: Rig) -> None:
    rig.bring_up(statusword=FAULT, error_code=0x7300)
    st = rig.drive.status()
    assert st.state == "FAULT"
    assert (st.error_code, st.error_text) == (0x7300, "node 3: FAULT, error code 0x7300 (sensor) in 0x603F")


def test_leaving_operation_enabled_by_itself_disarms_and_never_re_enables(rig: Rig) -> None:
    rig.enable()
    rig.tpdo_status(SOD)
    rig.cycle()
    assert not rig.drive.status().armed
    rig.tpdo_status(SOD)
    rig.cycle()
    assert rig.rpdos(rig.take())[-1] == "00 00 00 00 00 00"


def test_an_sdo_abort_fails_the_bring_up_naming_node_object_and_abort_code(rig: Rig) -> None:
    rig.drive.request_enable(0.0)
    rig.take()
    rig.send(SDO_TX, bytes.fromhex("80 00 14 01 00 00 02 06"))  # abort 0x06020000 on 0x1400:01
    rig.cycle()
    st = rig.drive.status()
    assert st.error_code == 0x06020000
    assert st.error_text == ("node 3: bring-up failed: SDO abort 0x06020000 (object does not exist in the "
                             "object dictionary) on write 0x1400:01 (RPDO1 off while mapping)")
    assert st.state == "BRING_UP_FAILED"


def test_an_unanswered_sdo_request_is_retried_then_fails_the_bring_up(rig: Rig) -> None:
    rig.drive.request_enable(0.0)
    requests = 0
    for _ in range(120):  # 1.2 s: three attempts of 0.3 s each
        requests += sum(1 for f in rig.take() if f[0] == SDO_RX)
        rig.cycle()
    assert requests == 3
    st = rig.drive.status()
    assert st.error_code == 0x05040000
    assert "no SDO answer to write 0x1400:01" in st.error_text


def test_a_heartbeat_is_proof_of_life_and_a_boot_up_while_running_disarms(rig: Rig) -> None:
    rig.enable()
    rig.send(HEARTBEAT, b"\x05")
    rig.cycle()
    assert rig.drive.status().alive_stamp_s == pytest.approx(rig.t_s - 0.01)
    rig.send(HEARTBEAT, b"\x00")  # boot-up: the drive restarted and lost its mapping
    rig.cycle()
    assert not rig.drive.status().armed
    assert not rig.drive.bring_up_done


def test_an_eds_without_a_needed_object_is_refused_at_construction(tmp_path: Path) -> None:
    text = DEFAULT_EDS_PATH.read_text()
    start = text.index("[60FF]")
    end = text.index("[6502]")
    bad = tmp_path / "no-target.eds"
    bad.write_text(text[:start] + text[end:])
    port = CanPort(can.Bus(interface="virtual", channel=f"cia402-unit-{uuid.uuid4().hex}"))
    try:
        with pytest.raises(DriveError, match=r"node 3: .*no object 0x60FF:00"):
            Cia402Drive("right", port, NODE, eds=bad)
    finally:
        port.close()


def test_node_ids_out_of_range_or_the_master_id_are_refused() -> None:
    port = CanPort(can.Bus(interface="virtual", channel=f"cia402-unit-{uuid.uuid4().hex}"))
    try:
        for bad in (0, 127, 128):
            with pytest.raises(ValueError, match=r"node id must be 1\.\.127"):
                Cia402Drive("right", port, bad)
    finally:
        port.close()


def test_two_drives_on_one_port_share_one_sync_per_cycle() -> None:
    channel = f"cia402-unit-{uuid.uuid4().hex}"
    wire = can.Bus(interface="virtual", channel=channel)
    port = CanPort(can.Bus(interface="virtual", channel=channel))
    try:
        Cia402Drive("right", port, 1)
        Cia402Drive("left", port, 2)
        port.end_cycle(0.0)
        ids = []
        while (msg := wire.recv(0)) is not None:
            ids.append(msg.arbitration_id)
        assert ids.count(SYNC) == 1
    finally:
        port.close()
        wire.shutdown()
