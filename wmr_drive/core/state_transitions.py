"""Every change of the daemon's `State` that the state machine makes, and what causes it. Pure.

`TRANSITIONS` is the state machine's diagram as data: the docs draw it (reference/generated/
state-machine.md) and the tests hold the machine to it (tests/conftest.py checks every
`StateMachine.set_state` of the whole suite against `allowed`), so the picture cannot drift.
"""

from __future__ import annotations

from dataclasses import dataclass

from wmr_drive.core.state_machine_types import State

__all__ = ["TRANSITIONS", "Transition", "allowed"]

_ARMED = frozenset({State.IDLE, State.TRACKING, State.TELEOP})
_RUNNING = frozenset(State) - {State.STOPPING}


@dataclass(frozen=True, slots=True)
class Transition:
    """From any of `sources` to `target`, caused by `cause`."""

    sources: frozenset[State]
    target: State
    cause: str


TRANSITIONS: tuple[Transition, ...] = (
    Transition(frozenset({State.STARTING}), State.IDLE,
               "both drives armed (closed loop) within safety.arm_timeout_s"),
    Transition(frozenset({State.STARTING}), State.TRACKING,
               "both drives armed, with a trajectory sent during start-up (run --trajectory)"),
    Transition(_ARMED, State.TRACKING,
               "cmd/trajectory; cmd/stop while moving (a deceleration to rest is tracked)"),
    Transition(frozenset({State.IDLE, State.TRACKING}), State.TELEOP, "cmd_vel"),
    Transition(frozenset({State.TRACKING, State.TELEOP}), State.IDLE,
               "at rest after cmd/stop or the trajectory's deceleration; cmd_vel silent for safety.cmd_vel_timeout_s"),
    Transition(frozenset({State.FAULT, State.ESTOP}), State.IDLE,
               "cmd/reset with the fault's cause gone: both drives re-armed"),
    Transition(_RUNNING - {State.FAULT}, State.FAULT,
               "a fault: arming failed or timed out, feedback or heartbeat late, a link lost, a drive's error, "
               "a control loop stall, a non-finite controller output"),
    Transition(_RUNNING - {State.ESTOP}, State.ESTOP, "cmd/estop"),
    Transition(_RUNNING, State.STOPPING, "a stop signal: zero and IDLE sent within safety.stop_timeout_s"),
)


def allowed(source: State, target: State) -> bool:
    """Whether the machine may go from `source` to `target` (staying is always allowed)."""
    return source == target or any(source in t.sources and target == t.target for t in TRANSITIONS)
