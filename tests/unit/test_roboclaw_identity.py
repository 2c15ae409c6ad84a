"""RoboClaw serial identity: Read Version (21) after every (re)open, before anything moves; exclusive opens.

Against the scripted controller of test_roboclaw_driver (lock-step), plus SerialTransport on a
pseudo-terminal for the variable-length reply and the exclusive lock.
"""

from __future__ import annotations

import os
import threading
import time
import tty
from collections.abc import Iterator
from pathlib import Path

import pytest
import serial

from drivers.roboclaw import RoboclawMotor, RoboclawPort
from drivers.roboclaw.identity import ERROR_IDENTITY, identity_mismatch
from drivers.roboclaw.protocol import (
    BadReply,
    CrcMismatch,
    NoReply,
    ShortReply,
    decode_version,
    version_reply_complete,
)
from drivers.roboclaw.transport import InProcessTransport, SerialTransport
from tests.unit.test_roboclaw_driver import ADDR, VERSION, FakeController, arm, crc, cycle, make


def make_expecting(ctl: FakeController, expected: str) -> tuple[RoboclawPort, RoboclawMotor, RoboclawMotor]:
    """The port and both motors of test_roboclaw_driver.make, expecting `expected` in the version."""
    transport = InProcessTransport(ctl.handle, 115200, available=lambda: ctl.present)
    port = RoboclawPort(transport, 115200, threaded=False, reopen_interval_s=0.2)
    right = RoboclawMotor("right", port, ADDR, "M1", 4096, expected_version=expected)
    left = RoboclawMotor("left", port, ADDR, "M2", 4096, direction=-1, expected_version=expected)
    return port, right, left


def version_reply(text: bytes = VERSION, address: int = ADDR) -> bytes:
    data = text + b"\0"
    return data + crc(bytes((address, 21)) + data)


# ------------------------------------------------------------------------ the reply
def test_a_version_reply_is_complete_two_bytes_after_its_nul_and_its_crc_covers_the_nul() -> None:
    reply = version_reply()
    assert not version_reply_complete(reply[:-1])
    assert version_reply_complete(reply)
    assert decode_version(ADDR, reply) == "USB Roboclaw 2x15a v4.2.8"
    assert not version_reply_complete(b"x" * 49) and version_reply_complete(b"x" * 50)  # never waits past 48 + 2


@pytest.mark.parametrize(
    ("reply", "error"),
    [
        (b"", NoReply),
        (VERSION, ShortReply),  # no NUL
        (version_reply()[:-1], ShortReply),  # CRC cut off
        (version_reply(address=0x81), CrcMismatch),  # another address answered
        (b"x" * 60, ShortReply),  # no NUL within 48 bytes
        (version_reply(b"\x01\x02garbage"), BadReply),  # a CRC-valid reply that is not text
    ],
    ids=["empty", "no-nul", "short-crc", "other-address", "too-long", "not-text"],
)
def test_unusable_version_replies_raise_bad_reply(reply: bytes, error: type[BadReply]) -> None:
    with pytest.raises(error):
        decode_version(ADDR, reply)


def test_identity_matches_a_case_insensitive_part_and_the_empty_expectation_accepts_any() -> None:
    assert identity_mismatch("USB Roboclaw 2x15a v4.2.8", "roboclaw") is None
    assert identity_mismatch("USB Roboclaw 2x15a v4.2.8", "2X15A") is None
    assert identity_mismatch("MCP266 2x60A v4.3.1", "") is None
    assert identity_mismatch("USB Roboclaw 2x7a v4.1.34", "2x15a") == "expected a version containing '2x15a'"


# ------------------------------------------------------------------------ the port
def test_read_version_is_the_first_request_and_the_bring_up_follows_in_the_same_cycle() -> None:
    ctl = FakeController()
    port, right, left = make(ctl)
    arm(port, right, left)
    assert ctl.log[0] == bytes((ADDR, 21))
    assert [r[1] for r in ctl.log].count(21) == 1  # once per open, not per cycle
    assert right.status().armed and left.status().armed


def test_a_wrong_controller_is_a_definitive_refusal_and_gets_nothing_but_read_version() -> None:
    ctl = FakeController()
    ctl.version = b"USB Roboclaw 2x7a v4.1.34\n"
    port, right, left = make_expecting(ctl, "2x15a")
    arm(port, right, left)
    for k in range(2, 6):
        cycle(port, (right, left), k * 0.01, (1.0, 1.0))
    assert {r[1] for r in ctl.log} == {21}
    assert ctl.speed_commands == []
    st = right.status()
    assert st.refused and not st.armed
    assert (st.error_code, st.state) == (ERROR_IDENTITY, "WRONG_CONTROLLER")
    assert st.error_text == ("roboclaw: address 0x80 answers 'USB Roboclaw 2x7a v4.1.34', "
                             "expected a version containing '2x15a'")
    assert port.counters()["serial_identity_mismatches"] == 2  # at open, and again on the request to arm


def test_an_address_that_never_answers_read_version_gets_no_command_at_all() -> None:
    ctl = FakeController()
    ctl.tamper = lambda req, rep: b"" if req[1] == 21 else rep
    port, right, left = make(ctl)
    arm(port, right, left)
    for k in range(2, 6):
        cycle(port, (right, left), k * 0.01, (1.0, 1.0))
    assert {r[1] for r in ctl.log} == {21}
    assert not right.status().armed and not right.status().refused  # silence is not a refusal: it may answer
    ctl.tamper = None
    arm(port, right, left, 0.1)
    assert right.status().armed


def test_after_every_reopen_the_controller_proves_itself_again_before_any_command() -> None:
    ctl = FakeController()
    port, right, left = make_expecting(ctl, "2x15a")
    arm(port, right, left)
    assert right.status().armed
    ctl.present = False
    cycle(port, (right, left), 0.02, (1.0, 1.0))
    ctl.present = True
    ctl.version = b"USB Roboclaw 2x60a v4.2.8\n"  # re-plugged: another controller came up on the path
    ctl.log.clear()
    port.poll(0.3)  # reopened: identity first
    cycle(port, (right, left), 0.31, (1.0, 1.0))
    assert port.counters()["serial_reopens"] == 1
    assert [r[1] for r in ctl.log] == [21]
    assert right.status().refused and right.status().state == "WRONG_CONTROLLER"


def test_request_enable_reads_the_version_again() -> None:
    ctl = FakeController()
    ctl.version = b"something else\n"
    port, right, left = make(ctl)  # the default expectation: "roboclaw"
    arm(port, right, left)
    assert right.status().refused
    ctl.version = VERSION  # the right controller was plugged in (same path, no re-open seen)
    arm(port, right, left, 0.05)
    assert right.status().armed and not right.status().refused


def test_two_motors_of_one_controller_must_expect_the_same_version() -> None:
    port = RoboclawPort(InProcessTransport(FakeController().handle, 115200), 115200, threaded=False)
    RoboclawMotor("right", port, ADDR, "M1", 4096, expected_version="2x15a")
    with pytest.raises(ValueError, match="expect different versions"):
        RoboclawMotor("left", port, ADDR, "M2", 4096, expected_version="2x30a")


# ------------------------------------------------------------------------ a real serial port (pty)
@pytest.fixture
def pty_link(tmp_path: Path) -> Iterator[tuple[int, str]]:
    """(master fd, a symlink to the slave) standing in for /dev/serial/by-id/..."""
    master, slave = os.openpty()
    tty.setraw(slave)
    link = tmp_path / "usb-Basicmicro_Inc._USB_Roboclaw_2x15A-if00"
    link.symlink_to(os.ttyname(slave))
    yield master, str(link)
    os.close(master)
    os.close(slave)


def test_serial_transport_returns_a_variable_length_reply_as_soon_as_it_is_complete(
    pty_link: tuple[int, str],
) -> None:
    master, link = pty_link
    transport = SerialTransport(link, 115200)

    def answer() -> None:
        request = os.read(master, 2)
        assert request == bytes((ADDR, 21))
        os.write(master, version_reply())

    responder = threading.Thread(target=answer)
    responder.start()
    try:
        t0 = time.monotonic()
        reply = transport.exchange(bytes((ADDR, 21)), 50, 5.0, version_reply_complete)
        elapsed_s = time.monotonic() - t0
    finally:
        responder.join(5.0)
        transport.close()
    assert reply == version_reply()
    assert elapsed_s < 2.5  # did not wait for the 50 bytes' 5 s timeout


def test_serial_ports_are_opened_exclusively(pty_link: tuple[int, str]) -> None:
    _, link = pty_link
    first = SerialTransport(link, 115200)
    try:
        with pytest.raises(serial.SerialException, match="exclusively lock"):
            SerialTransport(link, 115200)
    finally:
        first.close()
    SerialTransport(link, 115200).close()  # released on close
