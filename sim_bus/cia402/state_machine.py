"""The CiA 402 drive state machine as pure functions: states, controlword transitions, ramps.

Controlword commands (bits 0..3, 7): disable voltage (bit 1 clear), quick stop (bit 1 set,
bit 2 clear), shutdown (xxx0 110), switch on (xxx0 111), enable operation (xxx0 1111), fault
reset (rising edge of bit 7, handled by the drive since it acts on its error state).
"""

from __future__ import annotations

import math
from enum import Enum
from typing import Final


class DriveState(Enum):
    """CiA 402 states with their statusword bits (remote, bit 9, is added to all)."""

    NOT_READY_TO_SWITCH_ON = 0x0000
    SWITCH_ON_DISABLED = 0x0040
    READY_TO_SWITCH_ON = 0x0031  # bit 4 voltage enabled, bit 5 quick stop (not active), bit 0
    SWITCHED_ON = 0x0033
    OPERATION_ENABLED = 0x0037
    QUICK_STOP_ACTIVE = 0x0017
    FAULT_REACTION_ACTIVE = 0x001F
    FAULT = 0x0008


POWER_ON: Final = frozenset({DriveState.READY_TO_SWITCH_ON, DriveState.SWITCHED_ON,
                             DriveState.OPERATION_ENABLED, DriveState.QUICK_STOP_ACTIVE})
"""States with the power stage on (a heartbeat-consumer timeout sends these to FAULT)."""
DRIVING: Final = frozenset({DriveState.OPERATION_ENABLED, DriveState.QUICK_STOP_ACTIVE})
"""States in which the motor follows the velocity demand."""
FROZEN: Final = frozenset({DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE, DriveState.NOT_READY_TO_SWITCH_ON})
"""States no controlword command leaves (only a fault reset leaves FAULT)."""

CW_FAULT_RESET: Final = 0x80
SW_REMOTE: Final = 0x0200
SW_TARGET_REACHED: Final = 0x0400


def statusword(state: DriveState, target_reached: bool) -> int:
    """0x6041 for a state (bit 9 remote always; bit 10 target reached when asked)."""
    sw = state.value | SW_REMOTE
    if target_reached:
        sw |= SW_TARGET_REACHED
    return sw


def controlword_transition(state: DriveState, cw: int) -> DriveState:
    """The state a controlword without the fault-reset bit leads to (CiA 402 transition numbers)."""
    if state in FROZEN:
        return state
    disable_voltage = not cw & 0x02
    quick_stop = bool(cw & 0x02) and not cw & 0x04
    shutdown = cw & 0x07 == 0x06
    switch_on = cw & 0x0F == 0x07
    enable = cw & 0x0F == 0x0F
    s = state
    if disable_voltage:
        return DriveState.SWITCH_ON_DISABLED  # transitions 7, 9, 10, 12
    if quick_stop:
        if s is DriveState.OPERATION_ENABLED:
            return DriveState.QUICK_STOP_ACTIVE  # 11
        if s in (DriveState.READY_TO_SWITCH_ON, DriveState.SWITCHED_ON):
            return DriveState.SWITCH_ON_DISABLED  # 7, 10
    elif shutdown:
        if s in (DriveState.SWITCH_ON_DISABLED, DriveState.SWITCHED_ON, DriveState.OPERATION_ENABLED):
            return DriveState.READY_TO_SWITCH_ON  # 2, 6, 8
    elif switch_on:
        if s in (DriveState.READY_TO_SWITCH_ON, DriveState.OPERATION_ENABLED):
            return DriveState.SWITCHED_ON  # 3, 5
    elif enable:
        if s is DriveState.READY_TO_SWITCH_ON:
            return DriveState.SWITCHED_ON  # 3 (4 follows on the next enable)
        if s is DriveState.SWITCHED_ON:
            return DriveState.OPERATION_ENABLED  # 4
    return s


def quick_stop_ends_disabled(option_code: int) -> bool:
    """True if a drive with quick stop option code 0x605A goes to SWITCH ON DISABLED once stopped
    (1..4 after the ramp, 0 at once since it does not ramp); 5..8 stay in QUICK STOP ACTIVE."""
    return 0 <= option_code <= 4


def ramp(value: float, target: float, rate: float, dt_s: float) -> float:
    """value moved toward target by at most rate * dt_s (units/s² times s)."""
    step = rate * dt_s
    if abs(target - value) <= step:
        return target
    return value + math.copysign(step, target - value)


class ConnectionLossReaction(Enum):
    """What the abort connection option code 0x6007 makes a drive do when it loses its master."""

    NONE = 0  # no action (the EMCY still goes out)
    FAULT = 1  # fault signal: FAULT
    DISABLE_VOLTAGE = 2  # disable voltage command: SWITCH ON DISABLED, the motor coasts
    QUICK_STOP = 3  # quick stop command: QUICK STOP ACTIVE, then as 0x605A says


def connection_loss_reaction(option_code: int) -> ConnectionLossReaction:
    """The reaction to 0x6007 = option_code; the manufacturer-specific (negative) and reserved
    values are taken as a fault, the safe choice."""
    if 0 <= option_code <= 3:
        return ConnectionLossReaction(option_code)
    return ConnectionLossReaction.FAULT
