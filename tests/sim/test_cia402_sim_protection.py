"""The emulated CiA 402 drive's own protection: 0x6007 on a lost master heartbeat, and refused writes.

Raw CANopen frames as in test_cia402_sim (the Drive helper), never drivers/.
"""

from __future__ import annotations

import struct

import pytest

from sim_bus.cia402 import DriveState
from sim_bus.cia402.state_machine import ConnectionLossReaction, connection_loss_reaction
from tests.sim.test_cia402_sim import EMCY, SDO_RX, SDO_TX, Drive, sdo_write

MASTER_HEARTBEAT = 0x77F
EMCY_8130_COMMUNICATION = bytes.fromhex("30 81 10 00 00 00 00 00")  # error register: communication only
EMCY_8130_FAULT = bytes.fromhex("30 81 11 00 00 00 00 00")  # generic | communication


def running_drive(abort_connection_option: int | None) -> Drive:
    """Configured, watching node 127 at 250 ms, 0x6007 written (unless None), enabled, driving 4096 counts/s."""
    d = Drive()
    d.take()
    d.configure()
    d.send(SDO_RX, sdo_write(0x1016, 1, (127 << 16) | 250, 4))
    if abort_connection_option is not None:
        answer = d.send(SDO_RX, sdo_write(0x6007, 0, abort_connection_option, 2))
        assert answer == [(SDO_TX, bytes.fromhex("60 07 60 00 00 00 00 00"))]
    d.enable()
    d.rpdo(0x0F, 4096)
    d.sync()  # csv: the target becomes the demand at SYNC
    d.send(MASTER_HEARTBEAT, b"\x05")
    assert d.sim.vel_setpoint_rev_s == pytest.approx(1.0)
    return d


@pytest.mark.parametrize(
    ("option", "state_after", "emcy"),
    [
        (None, DriveState.FAULT, EMCY_8130_FAULT),  # the EDS default, 1: fault signal
        (1, DriveState.FAULT, EMCY_8130_FAULT),
        (2, DriveState.SWITCH_ON_DISABLED, EMCY_8130_COMMUNICATION),  # disable voltage: coasts
        (3, DriveState.SWITCH_ON_DISABLED, EMCY_8130_COMMUNICATION),  # quick stop: 0x6085 stops it in 4 ms
        (0, DriveState.OPERATION_ENABLED, EMCY_8130_COMMUNICATION),  # no action
    ],
    ids=["default", "fault", "disable-voltage", "quick-stop", "no-action"],
)
def test_a_lost_master_heartbeat_does_what_0x6007_says(option: int | None, state_after: DriveState,
                                                      emcy: bytes) -> None:
    d = running_drive(option)
    assert [f for f in d.advance(0.24) if f[0] == EMCY] == []
    assert [f for f in d.advance(0.26) if f[0] == EMCY] == [(EMCY, emcy)]
    assert d.sim.state is state_after


def test_quick_stop_on_connection_loss_ramps_to_zero_then_switches_on_disabled_per_0x605a() -> None:
    d = running_drive(3)
    d.send(SDO_RX, sdo_write(0x6085, 0, 8192, 4))  # 2 rev/s²: the ramp from 1 rev/s takes 0.5 s
    d.advance(0.24)
    d.advance(0.26)
    assert d.sim.state is DriveState.QUICK_STOP_ACTIVE
    d.advance(0.50)
    assert d.sim.vel_setpoint_rev_s == pytest.approx(1.0 - 2.0 * 0.26)  # braking, not coasting
    d.advance(1.0)
    assert d.sim.vel_setpoint_rev_s == 0.0
    assert d.sim.state is DriveState.SWITCH_ON_DISABLED  # 0x605A = 2 (EDS default)


def test_connection_loss_reactions_outside_the_profile_are_a_fault() -> None:
    assert connection_loss_reaction(3) is ConnectionLossReaction.QUICK_STOP
    assert connection_loss_reaction(-1) is ConnectionLossReaction.FAULT  # manufacturer-specific
    assert connection_loss_reaction(7) is ConnectionLossReaction.FAULT  # reserved


def test_a_refused_write_is_answered_with_the_chosen_abort_code_and_not_stored() -> None:
    d = Drive()
    d.take()
    d.sim.refuse_writes[(0x1A01, 2)] = 0x0604_0041
    d.send(SDO_RX, sdo_write(0x1801, 1, 0xC0000285, 4))
    d.send(SDO_RX, sdo_write(0x1A01, 0, 0, 1))
    answer = d.send(SDO_RX, sdo_write(0x1A01, 2, 0x606C0020, 4))
    assert answer == [(SDO_TX, bytes.fromhex("80 01 1a 02") + struct.pack("<I", 0x0604_0041))]
    other = d.send(SDO_RX, sdo_write(0x1A01, 1, 0x60640020, 4))  # only the chosen object is refused
    assert other == [(SDO_TX, bytes.fromhex("60 01 1a 01 00 00 00 00"))]
