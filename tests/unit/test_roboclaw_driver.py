"""RoboclawPort + RoboclawMotor against a scripted controller (written here from the manual, CRC by binascii).

Lock-step (threaded=False) tests check the cycle logic deterministically; two threaded tests
check that the exchange runs on the port's own thread and never on the caller's.
"""

from __future__ import annotations

import binascii
import math
import struct
import threading
from collections.abc import Callable

import pytest

from drivers.base import Port, WheelDrive
from drivers.roboclaw import RoboclawMotor, RoboclawPort
from drivers.roboclaw.transport import InProcessTransport, PortLost

ADDR = 0x80


def crc(data: bytes) -> bytes:
    return binascii.crc_hqx(data, 0).to_bytes(2, "big")


VERSION = b"USB Roboclaw 2x15a v4.2.8\n"


class FakeController:
    """Answers 14, 37 (0xFF), 16/17 (u32 + status), 21 (version), 79 (two i32), 90 (u32) at address 0x80."""

    def __init__(self) -> None:
        self.version = VERSION  # the Read Version text (line feed included; the NUL is added)
        self.counts = {16: 0, 17: 0}
        self.enc_status = {16: 0, 17: 0}
        self.speeds = (0, 0)
        self.status = 0
        self.log: list[bytes] = []  # every request received
        self.speed_commands: list[tuple[int, int]] = []
        self.serial_timeout: int | None = None
        self.tamper: Callable[[bytes, bytes], bytes] | None = None  # (request, reply) -> reply sent
        self.present = True

    def handle(self, request: bytes) -> bytes:
        self.log.append(request)
        address, command = request[0], request[1]
        assert address == ADDR
        if command in (14, 37):
            assert request[-2:] == crc(request[:-2]), "driver sent a bad CRC"
            if command == 14:
                self.serial_timeout = request[2]
            else:
                self.speed_commands.append(struct.unpack(">ii", request[2:10]))
            out = b"\xff"
        elif command in (16, 17):
            data = struct.pack(">IB", self.counts[command] & 0xFFFFFFFF, self.enc_status[command])
            out = data + crc(request + data)
        elif command == 79:
            data = struct.pack(">ii", *self.speeds)
            out = data + crc(request + data)
        elif command == 90:
            data = struct.pack(">I", self.status)
            out = data + crc(request + data)
        elif command == 21:
            data = self.version + b"\0"
            out = data + crc(request + data)
        else:
            raise AssertionError(f"unexpected command {command}")
        return self.tamper(request, out) if self.tamper is not None else out


def make(ctl: FakeController, *, right_dir: int = 1, left_dir: int = -1, gear: float = 1.0,
         **port_kwargs: object) -> tuple[RoboclawPort, RoboclawMotor, RoboclawMotor]:
    transport = InProcessTransport(ctl.handle, 115200, available=lambda: ctl.present)
    port = RoboclawPort(transport, 115200, threaded=False, reopen_interval_s=0.2, **port_kwargs)  # type: ignore[arg-type]
    right = RoboclawMotor("right", port, ADDR, "M1", 4096, gear_ratio=gear, direction=right_dir, serial_timeout_s=0.5)
    left = RoboclawMotor("left", port, ADDR, "M2", 4096, gear_ratio=gear, direction=left_dir, serial_timeout_s=0.5)
    return port, right, left


def cycle(port: RoboclawPort, drives: tuple[RoboclawMotor, ...], now_s: float, speeds: tuple[float, ...]) -> None:
    """One control cycle as the daemon runs it: poll, read, set every drive, end_cycle."""
    port.poll(now_s)
    for d, w in zip(drives, speeds, strict=True):
        d.set_wheel_speed(w, now_s)
    port.end_cycle(now_s)


def arm(port: RoboclawPort, right: RoboclawMotor, left: RoboclawMotor, now_s: float = 0.0) -> None:
    port.poll(now_s)
    right.request_enable(now_s)
    left.request_enable(now_s)
    right.set_wheel_speed(0.0, now_s)
    left.set_wheel_speed(0.0, now_s)
    port.end_cycle(now_s)
    port.poll(now_s + 0.01)


def test_port_and_motor_implement_the_generic_interfaces() -> None:
    port, right, left = make(FakeController())
    assert isinstance(port, Port)
    assert isinstance(right, WheelDrive) and isinstance(left, WheelDrive)


def test_bring_up_sets_the_serial_timeout_reads_status_zeroes_speeds_then_arms() -> None:
    ctl = FakeController()
    port, right, left = make(ctl)
    assert not right.status().armed
    arm(port, right, left)
    writes = [r[:2] for r in ctl.log if r[1] in (14, 37, 90)]
    assert writes[:3] == [bytes([ADDR, 14]), bytes([ADDR, 90]), bytes([ADDR, 37])]
    assert ctl.serial_timeout == 5  # 0.5 s in 100 ms units
    assert ctl.speed_commands == [(0, 0)]
    assert right.status().armed and left.status().armed
    assert right.status().state == "SPEED_CONTROL"


def test_wheel_speed_becomes_signed_counts_per_second_through_gear_and_direction() -> None:
    ctl = FakeController()
    port, right, left = make(ctl, gear=2.0)
    arm(port, right, left)
    cycle(port, (right, left), 0.02, (1.0, 1.0))
    # 1 rad/s * 4096 counts/rev * 2 motor rev per wheel rev / 2π = 1303.8 -> 1304; left mirrored: -1304
    assert ctl.speed_commands[-1] == (1304, -1304)


def test_speeds_set_before_arming_go_out_as_zero() -> None:
    ctl = FakeController()
    port, right, left = make(ctl)
    cycle(port, (right, left), 0.0, (5.0, 5.0))
    assert ctl.speed_commands == [(0, 0)]


def test_feedback_is_angle_from_the_first_count_and_speed_from_ispeeds_stamped_at_poll() -> None:
    ctl = FakeController()
    port, right, left = make(ctl)
    ctl.counts = {16: 1000, 17: 1000}
    arm(port, right, left, 0.0)
    ctl.counts = {16: 1000 + 2048, 17: 1000 - 1024}
    ctl.speeds = (4096, -4096)
    port.poll(0.05)
    fb_r, fb_l = right.feedback(), left.feedback()
    assert fb_r is not None and fb_l is not None
    # right: +2048 counts = half a motor turn = π rad; left: -1024 counts mirrored = +π/2 rad
    assert fb_r.angle_rad == pytest.approx(math.pi)
    assert fb_l.angle_rad == pytest.approx(math.pi / 2)
    # 4096 counts/s = one turn per second = 2π rad/s; the left one mirrored, forward too
    assert fb_r.speed_rad_s == pytest.approx(2 * math.pi)
    assert fb_l.speed_rad_s == pytest.approx(2 * math.pi)
    assert fb_r.stamp_s == 0.05
    assert right.status().alive_stamp_s == 0.05


def test_encoder_counts_unwrap_through_the_32_bit_wrap() -> None:
    ctl = FakeController()
    port, right, left = make(ctl)
    ctl.counts[16] = 0xFFFFFF00
    arm(port, right, left)
    ctl.counts[16] = 0x100  # 0x200 counts later, past the wrap
    ctl.enc_status[16] = 0x04  # overflow
    port.poll(0.02)
    fb = right.feedback()
    assert fb is not None
    assert fb.angle_rad == pytest.approx(0x200 / 4096 * 2 * math.pi)  # 512 counts = 1/8 turn
    assert port.counters()["encoder_wraps"] == 1


def test_a_crc_error_is_counted_and_retried_and_never_becomes_a_value() -> None:
    ctl = FakeController()
    port, right, left = make(ctl)
    arm(port, right, left)
    bad_once = {"left": 1}

    def corrupt_first_16(request: bytes, reply: bytes) -> bytes:
        if request[1] == 16 and bad_once["left"]:
            bad_once["left"] = 0
            return bytes([0xDE, 0xAD, 0xBE, 0xEF]) + reply[4:]  # garbage count, the old CRC
        return reply

    ctl.tamper = corrupt_first_16
    ctl.counts[16] = 4096
    port.poll(0.02)
    c = port.counters()
    assert c["serial_crc_errors"] == 1 and c["serial_retries"] == 1
    fb = right.feedback()
    assert fb is not None and fb.angle_rad == pytest.approx(2 * math.pi)  # the retried, good reading


@pytest.mark.parametrize(
    ("tamper", "counter"),
    [
        (lambda req, rep: b"" if req[1] == 79 else rep, "serial_no_replies"),
        (lambda req, rep: rep[:3] if req[1] == 79 else rep, "serial_short_replies"),
        (lambda req, rep: rep[:-1] + bytes([rep[-1] ^ 1]) if req[1] == 79 else rep, "serial_crc_errors"),
    ],
    ids=["missing", "short", "crc"],
)
def test_persistent_bad_replies_leave_the_feedback_to_age(tamper: Callable[[bytes, bytes], bytes],
                                                          counter: str) -> None:
    ctl = FakeController()
    port, right, left = make(ctl)
    arm(port, right, left, 0.0)
    assert right.feedback() is not None and right.feedback().stamp_s == 0.01  # type: ignore[union-attr]
    ctl.tamper = tamper
    for k in range(2, 8):
        cycle(port, (right, left), k * 0.01, (0.0, 0.0))
    fb = right.feedback()
    assert fb is not None and fb.stamp_s == 0.01  # not renewed: the supervisor sees 60 ms old feedback
    assert port.counters()[counter] == 6 * 3  # 6 cycles x 3 attempts


def test_a_nack_on_a_write_is_counted() -> None:
    ctl = FakeController()
    port, right, left = make(ctl)
    ctl.tamper = lambda req, rep: b"\x00" if req[1] == 37 else rep
    cycle(port, (right, left), 0.0, (0.0, 0.0))
    assert port.counters()["serial_nacks"] == 3


def test_an_error_bit_of_m1_faults_the_right_wheel_only_and_disarms_it() -> None:
    ctl = FakeController()
    port, right, left = make(ctl, status_every=1)
    arm(port, right, left)
    ctl.status = 0x40  # M1 driver fault
    port.poll(0.02)
    st_r, st_l = right.status(), left.status()
    assert (st_r.error_code, st_r.state, st_r.armed) == (0x40, "ERROR", False)
    assert "M1_DRIVER_FAULT" in st_r.error_text
    assert (st_l.error_code, st_l.armed) == (0, True)
    ctl.status = 0
    port.poll(0.03)
    assert not right.status().armed  # cleared error: still disarmed until request_enable


def test_forget_commands_drops_the_speed_not_yet_sent() -> None:
    ctl = FakeController()
    port, right, left = make(ctl)
    arm(port, right, left)
    right.set_wheel_speed(1.0, 0.02)
    left.set_wheel_speed(1.0, 0.02)
    right.forget_commands()
    left.forget_commands()
    port.end_cycle(0.02)
    assert ctl.speed_commands == [(0, 0)]  # only the bring-up's zero: nothing else went out


def test_a_vanished_port_faults_at_once_reopens_and_sends_nothing_queued_before() -> None:
    ctl = FakeController()
    port, right, left = make(ctl)
    arm(port, right, left)
    cycle(port, (right, left), 0.02, (1.0, 1.0))
    assert ctl.speed_commands[-1] == (652, -652)  # 4096 / 2π = 651.9
    ctl.present = False
    right.set_wheel_speed(1.0, 0.03)
    left.set_wheel_speed(1.0, 0.03)
    port.end_cycle(0.03)  # the write finds the port gone
    port.poll(0.04)
    st = right.status()
    assert (st.armed, st.state) == (False, "PORT_LOST")
    assert port.counters()["serial_port_lost"] == 1
    ctl.present = True
    sent_before = len(ctl.speed_commands)
    port.poll(0.10)  # within reopen_interval_s (0.2 s) of the loss: not retried yet
    assert port.counters()["serial_reopens"] == 0
    port.poll(0.25)
    assert port.counters()["serial_reopens"] == 1
    assert right.status().state == "DISARMED" and not right.status().armed
    cycle(port, (right, left), 0.26, (1.0, 1.0))  # the loop still asks for speed: not armed, zero goes out
    assert ctl.speed_commands[sent_before:] == [(0, 0)]
    arm(port, right, left, 0.27)
    assert right.status().armed


def test_close_commands_zero_speed_and_closes_the_port() -> None:
    ctl = FakeController()
    port, right, left = make(ctl)
    arm(port, right, left)
    cycle(port, (right, left), 0.02, (1.0, 1.0))
    port.close()
    assert ctl.speed_commands[-1] == (0, 0)
    port.close()  # idempotent


# ------------------------------------------------------------------------ threaded mode
class BlockingTransport:
    """A transport whose exchanges wait until the test releases them; records their threads."""

    def __init__(self, ctl: FakeController) -> None:
        self.ctl = ctl
        self.release = threading.Event()
        self.threads: set[str] = set()
        self.entered = threading.Event()

    @property
    def is_open(self) -> bool:
        return True

    def exchange(self, request: bytes, reply_len: int, timeout_s: float,
                 complete: Callable[[bytes], bool] | None = None) -> bytes:
        self.threads.add(threading.current_thread().name)
        self.entered.set()
        if not self.release.wait(5.0):
            raise PortLost("test timed out")
        return self.ctl.handle(request)[:reply_len]

    def reopen(self) -> bool:
        return True

    def close(self) -> None:
        self.release.set()


def test_the_exchange_runs_on_the_io_thread_and_end_cycle_does_not_wait_for_it() -> None:
    ctl = FakeController()
    transport = BlockingTransport(ctl)
    port = RoboclawPort(transport, 115200, threaded=True, budget_fraction=1.0, period_s=10.0)
    right = RoboclawMotor("right", port, ADDR, "M1", 4096)
    left = RoboclawMotor("left", port, ADDR, "M2", 4096, direction=-1)
    try:
        right.request_enable(0.0)
        left.request_enable(0.0)
        port.end_cycle(0.0)  # returns although the controller has not answered anything yet
        assert transport.entered.wait(2.0)
        assert not right.status().armed
        transport.release.set()
        for _ in range(200):
            port.poll(0.0)
            if right.status().armed and right.feedback() is not None:
                break
            threading.Event().wait(0.01)
        assert right.status().armed and right.feedback() is not None
        assert transport.threads == {"roboclaw-io"}
    finally:
        port.close()


def test_threaded_feedback_is_stamped_with_the_injected_clock_at_reception() -> None:
    ctl = FakeController()
    clock_value = [123.0]
    port = RoboclawPort(InProcessTransport(ctl.handle, 115200), 115200, threaded=True,
                        clock=lambda: clock_value[0], period_s=10.0)
    right = RoboclawMotor("right", port, ADDR, "M1", 4096)
    try:
        port.end_cycle(0.0)
        for _ in range(200):
            port.poll(0.0)
            if right.feedback() is not None:
                break
            threading.Event().wait(0.01)
        fb = right.feedback()
        assert fb is not None and fb.stamp_s == 123.0
    finally:
        port.close()
