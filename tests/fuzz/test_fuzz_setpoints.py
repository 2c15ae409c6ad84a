"""The state machine on arbitrary readings and commands never asks for a non-finite or over-limit wheel speed.

Every cycle draws each wheel's feedback (fresh, stale, missing, NaN, inf, huge), each drive's
status (armed or not, errors, refusals, heartbeat ages) and a few commands (teleop with any
numbers, trajectories, stop, e-stop, reset, pose). Whatever the sequence, the wheel speeds the
step asks the loop to send are finite and within the wheel speed limit.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from drivers.base import DriveStatus, WheelFeedback
from tests.fuzz.helpers import FUZZ_DEPTHS, fuzz
from tests.unit.test_state_machine import GEOMETRY, params
from wmr_drive.core.state_machine import (
    CmdVel,
    CycleInputs,
    EStop,
    QueuedCommand,
    SetPose,
    StartTrajectory,
    StateMachine,
    Stop,
)
from wmr_drive.core.state_machine_types import Reset
from wmr_drive.runtime.trajectory_specs import parse_trajectory

LIMIT_RAD_S = 20.0
ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True)
SANE = st.floats(-3.0, 3.0)
TRAJECTORIES = [
    {"kind": "line", "start": [0, 0], "end": [2, 1], "speed": 0.5},
    {"kind": "circle", "radius": 0.5, "speed": 0.4, "direction": "cw"},
    {"kind": "waypoints", "points": [[0, 0], [1, 0], [1, 1]], "speed": 0.3},
    {"kind": "hold"},
]


# Readings are drawn as ages [s] and values; the test stamps them on its clock (strategies that
# depend on nothing are what hypothesis can shrink and replay).
FEEDBACK = st.one_of(
    st.tuples(st.just(0.0), st.floats(-1e6, 1e6), st.floats(-30.0, 30.0)),  # fresh
    st.tuples(st.floats(0.05, 5.0), st.floats(-1e6, 1e6), st.floats(-30.0, 30.0)),  # stale
    st.tuples(st.floats(0.0, 0.2), ANY_FLOAT, ANY_FLOAT),  # wild
    st.none(),
)
STATUS = st.one_of(
    st.none(),  # armed and alive now
    st.tuples(st.booleans(), st.sampled_from(["UNKNOWN", "FAULT", "ARMING"]), st.sampled_from([0, 0x2310, 0x06040041]),
              st.one_of(st.none(), st.floats(0.0, 3.0)), st.booleans()),
)
COMMAND = st.one_of(
    st.builds(lambda v, w: ("cmd_vel", v, w), SANE, SANE),
    st.builds(lambda v, w: ("cmd_vel", v, w), ANY_FLOAT, ANY_FLOAT),
    st.builds(lambda t: ("trajectory", t), st.sampled_from(range(len(TRAJECTORIES)))),
    st.builds(lambda x, y, th: ("pose", x, y, th), ANY_FLOAT, ANY_FLOAT, ANY_FLOAT),
    st.sampled_from([("stop",), ("estop",), ("reset",)]),
)
CYCLES = st.lists(st.tuples(FEEDBACK, FEEDBACK, STATUS, STATUS, st.lists(COMMAND, max_size=2)), min_size=1, max_size=80)


def feedback(spec: Any, now_s: float) -> WheelFeedback | None:
    if spec is None:
        return None
    age_s, angle_rad, speed_rad_s = spec
    return WheelFeedback(angle_rad, speed_rad_s, now_s - age_s)


def status(spec: Any, now_s: float) -> DriveStatus:
    if spec is None:
        return DriveStatus(armed=True, state="CLOSED_LOOP", error_code=0, error_text="", alive_stamp_s=now_s)
    armed, state, code, age_s, refused = spec
    return DriveStatus(armed=armed, state=state, error_code=code, error_text="x",
                       alive_stamp_s=None if age_s is None else now_s - age_s, refused=refused)


def command(spec: tuple[Any, ...], now_s: float) -> Any:
    kind = spec[0]
    if kind == "cmd_vel":
        return CmdVel(spec[1], spec[2], now_s)
    if kind == "trajectory":
        return StartTrajectory(parse_trajectory(TRAJECTORIES[spec[1]]))
    if kind == "pose":
        return SetPose(spec[1], spec[2], spec[3])
    return {"stop": Stop, "estop": EStop, "reset": Reset}[kind]()


@pytest.mark.parametrize("examples", FUZZ_DEPTHS)
def test_no_reading_or_command_sequence_makes_a_non_finite_or_over_limit_wheel_speed(examples: int) -> None:
    @given(CYCLES)
    def prop(sequence: list[tuple[Any, ...]]) -> None:
        machine = StateMachine(params(wheel_speed_limit_rad_s=LIMIT_RAD_S), GEOMETRY)
        ticket = 0
        for k, (fb_r, fb_l, st_r, st_l, commands) in enumerate(sequence):
            now_s = k * 0.01
            queued = []
            for c in commands if k % 7 == 0 else ():  # commands now and then, readings every cycle
                ticket += 1
                queued.append(QueuedCommand(ticket, command(c, now_s)))
            inputs = CycleInputs(now_s, None if k == 0 else 0.01, feedback(fb_r, now_s), feedback(fb_l, now_s),
                                 status(st_r, now_s), status(st_l, now_s))
            out = machine.step(inputs, queued)
            if out.wheel_speeds_rad_s is not None:
                for w in out.wheel_speeds_rad_s:
                    assert math.isfinite(w) and abs(w) <= LIMIT_RAD_S + 1e-9, (w, machine.state)

    fuzz(prop, examples, scale=0.5)
