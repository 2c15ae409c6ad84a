"""The CiA 402 drive state machine, host side: pure functions of the statusword.

`decode_state(statusword)` names the drive's state (CiA 402 statusword masks, also in
canopen's `State402.SW_MASK`); `next_controlword(state, goal, last_controlword, reset)` is
the one controlword to send this cycle to move one transition toward the goal. The driver
calls it once per control cycle with the latest statusword, never waiting: this replaces
canopen's `BaseNode402.state` setter, which busy-waits up to 0.8 s.

Controlword commands (bits 7, 3..0): shutdown 0x06, switch on 0x07, enable operation 0x0F,
disable voltage 0x00, quick stop 0x02, fault reset 0x80 (on the rising edge of bit 7).
"""

from __future__ import annotations

from enum import Enum
from typing import Final

__all__ = [
    "CW_DISABLE_VOLTAGE",
    "CW_ENABLE_OPERATION",
    "CW_FAULT_RESET",
    "CW_QUICK_STOP",
    "CW_SHUTDOWN",
    "CW_SWITCH_ON",
    "Goal",
    "State402",
    "decode_state",
    "next_controlword",
]

CW_SHUTDOWN: Final = 0x0006
CW_SWITCH_ON: Final = 0x0007
CW_ENABLE_OPERATION: Final = 0x000F
CW_DISABLE_VOLTAGE: Final = 0x0000
CW_QUICK_STOP: Final = 0x0002
CW_FAULT_RESET: Final = 0x0080


class State402(Enum):
    """Drive states of CiA 402 with their statusword (mask, value)."""

    NOT_READY_TO_SWITCH_ON = (0x4F, 0x00)
    SWITCH_ON_DISABLED = (0x4F, 0x40)
    READY_TO_SWITCH_ON = (0x6F, 0x21)
    SWITCHED_ON = (0x6F, 0x23)
    OPERATION_ENABLED = (0x6F, 0x27)
    QUICK_STOP_ACTIVE = (0x6F, 0x07)
    FAULT_REACTION_ACTIVE = (0x4F, 0x0F)
    FAULT = (0x4F, 0x08)
    UNKNOWN = (0x00, 0x01)  # a statusword matching no state (never matches: value outside mask)


_DECODE_ORDER: Final = tuple(s for s in State402 if s is not State402.UNKNOWN)


def decode_state(statusword: int) -> State402:
    """The state a statusword reports, e.g. 0x0627 -> OPERATION_ENABLED; UNKNOWN if none."""
    for state in _DECODE_ORDER:
        mask, value = state.value
        if statusword & mask == value:
            return state
    return State402.UNKNOWN


class Goal(Enum):
    """Where the host wants the drive."""

    ENABLED = "enabled"  # OPERATION ENABLED: the motor follows the target velocity
    DISABLED = "disabled"  # SWITCH ON DISABLED, via QUICK STOP ACTIVE when running


def next_controlword(state: State402, goal: Goal, last_controlword: int, fault_reset: bool) -> int:
    """The controlword that moves the drive one transition toward `goal` from `state`.

    fault_reset: a fault reset is wanted (only after an explicit request): in FAULT the
    controlword alternates 0x00 / 0x80 so that bit 7 rises; without it, FAULT holds 0x00.
    QUICK STOP ACTIVE is left through SWITCH ON DISABLED (disable voltage, transition 12),
    never straight back to OPERATION ENABLED, so re-enabling always restarts from standstill.
    """
    if state is State402.FAULT:
        if fault_reset and not last_controlword & CW_FAULT_RESET:
            return CW_FAULT_RESET
        return CW_DISABLE_VOLTAGE
    if goal is Goal.DISABLED:
        if state is State402.OPERATION_ENABLED:
            return CW_QUICK_STOP  # transition 11: brake on the quick-stop ramp first
        return CW_DISABLE_VOLTAGE  # transitions 7, 10, 12; a no-op elsewhere
    if state is State402.SWITCH_ON_DISABLED:
        return CW_SHUTDOWN  # transition 2
    if state is State402.READY_TO_SWITCH_ON:
        return CW_SWITCH_ON  # transition 3
    if state in (State402.SWITCHED_ON, State402.OPERATION_ENABLED):
        return CW_ENABLE_OPERATION  # transition 4, then hold
    # NOT READY TO SWITCH ON, FAULT REACTION ACTIVE (the drive moves on by itself),
    # QUICK STOP ACTIVE (transition 12 first), UNKNOWN: disable voltage is safe everywhere.
    return CW_DISABLE_VOLTAGE
