"""CiA 402 drive-side protection and definitive refusals, against the scripted drive of test_cia402_drive.

- 0x6007 (abort connection option code) is written after NMT start, while the 402 state machine
  takes its first steps, and the drive arms only once it is answered;
- a refused bring-up step (SDO abort) or one unanswered after every retry is a definitive
  refusal (`DriveStatus.refused`) naming node, object and code, which only request_enable clears.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator

import pytest

from tests.unit.test_cia402_drive import ENABLED, READY, RPDO1, SDO_RX, SDO_TX, SOD, SWITCHED_ON, Rig

ABORT_6007 = "2b 07 60 00 03 00 00 00"  # 0x6007 = 3 (quick stop), INTEGER16


@pytest.fixture
def rig() -> Iterator[Rig]:
    r = Rig()
    yield r
    r.close()


def run_to_nmt_start(rig: Rig) -> list[tuple[int, str]]:
    """request_enable, then answer every SDO request up to NMT start; the frames after it."""
    rig.drive.request_enable(rig.t_s)
    for _ in range(60):
        frames = rig.take()
        if (0x000, "01 03") in frames:
            return frames[frames.index((0x000, "01 03")) + 1:]
        for can_id, request in frames:
            if can_id == SDO_RX:
                rig.answer_sdo(request)
        rig.cycle()
    raise AssertionError("no NMT start")


def abort(rig: Rig, request: str, code: int) -> None:
    data = bytes.fromhex(request)
    rig.send(SDO_TX, bytes([0x80]) + data[1:4] + struct.pack("<I", code))


def test_0x6007_goes_out_with_nmt_start_and_the_state_machine_runs_meanwhile(rig: Rig) -> None:
    after_start = run_to_nmt_start(rig)
    assert (SDO_RX, ABORT_6007) in after_start  # right behind NMT start, in the same poll
    assert not rig.drive.bring_up_done
    rig.cycle()  # 0x6007 not answered yet: the RPDO stream has started all the same
    words = rig.rpdos(rig.take())
    assert words == ["06 00 00 00 00 00"]  # shutdown: from the statusword read before NMT start


def test_the_drive_arms_only_once_0x6007_is_answered(rig: Rig) -> None:
    run_to_nmt_start(rig)
    replies = {"06": READY, "07": SWITCHED_ON, "0f": ENABLED}
    for _ in range(6):  # the drive reaches OPERATION ENABLED with 0x6007 still unanswered
        rig.cycle()
        words = rig.rpdos(rig.take())
        rig.tpdo_status(replies.get(words[-1][:2], SOD))
        rig.tpdo_feedback(0, 0)
    rig.cycle()
    assert rig.drive.state402.name == "OPERATION_ENABLED"
    assert not rig.drive.status().armed
    rig.answer_sdo(ABORT_6007)
    rig.tpdo_status(ENABLED)
    rig.cycle()
    rig.cycle()
    assert rig.drive.bring_up_done
    assert rig.drive.status().armed


def test_a_refused_0x6007_is_a_definitive_refusal_and_walks_the_drive_back_to_switch_on_disabled(rig: Rig) -> None:
    run_to_nmt_start(rig)
    rig.cycle()
    rig.tpdo_status(READY)
    abort(rig, ABORT_6007, 0x0609_0030)  # invalid value
    rig.cycle()
    st = rig.drive.status()
    assert st.refused and not st.armed
    assert st.error_code == 0x0609_0030
    assert st.error_text == ("node 3: bring-up failed: SDO abort 0x06090030 (invalid value for parameter) "
                             "on write 0x6007:00 (abort connection option code: quick stop)")
    assert st.state == "BRING_UP_FAILED"
    rig.take()
    rig.cycle()
    assert rig.rpdos(rig.take()) == ["00 00 00 00 00 00"]  # disable voltage, target 0


def test_an_sdo_abort_on_a_tpdo_mapping_entry_names_the_object_that_could_not_be_mapped(rig: Rig) -> None:
    rig.drive.request_enable(0.0)
    for _ in range(40):
        frames = [f for f in rig.take() if f[0] == SDO_RX]
        for _, request in frames:
            if request.startswith("23 01 1a 02"):  # 0x1A01:02 = velocity actual value
                abort(rig, request, 0x0604_0041)
            else:
                rig.answer_sdo(request)
        rig.cycle()
        if rig.drive.status().refused:
            break
    st = rig.drive.status()
    assert st.refused
    assert st.error_code == 0x0604_0041
    assert st.error_text == ("node 3: bring-up failed: SDO abort 0x06040041 (object cannot be mapped to the PDO) "
                             "on write 0x1A01:02 (TPDO2 entry 2 = 0x606C:00 Velocity actual value)")


def test_a_bring_up_without_answers_is_refused_after_its_retries_and_request_enable_starts_over(rig: Rig) -> None:
    rig.drive.request_enable(0.0)
    for _ in range(100):
        rig.take()
        rig.cycle()
    st = rig.drive.status()
    assert st.refused and st.error_code == 0x0504_0000
    rig.drive.request_enable(rig.t_s)
    st = rig.drive.status()
    assert not st.refused and st.error_code == 0
    assert st.state == "CONFIGURING"


def test_no_refusal_while_configuring_or_running(rig: Rig) -> None:
    rig.drive.request_enable(0.0)
    assert not rig.drive.status().refused
    rig.enable()
    assert not rig.drive.status().refused


def test_rpdos_stop_when_the_drive_reboots_after_nmt_start(rig: Rig) -> None:
    run_to_nmt_start(rig)
    rig.send(0x703, b"\x00")  # boot-up before 0x6007 was answered: the mapping is gone
    rig.cycle()
    rig.take()
    rig.cycle()
    assert [f for f in rig.take() if f[0] == RPDO1] == []
    assert not rig.drive.status().armed
