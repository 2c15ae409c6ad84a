"""Shared fixtures of the simulator tests: raw-frame helpers, the ODrive DBC, leak checks."""

from __future__ import annotations

import struct
import threading
import uuid
from collections.abc import Iterator
from typing import Any

import can
import pytest

from sim_bus.robot import SimParams, SimRobot
from tests.odrive_dbcs import DBC_05

# CANSimple command ids, written here from the spec (tests never import drivers/).
HEARTBEAT, ESTOP, SET_AXIS_STATE, ENCODER = 0x01, 0x02, 0x07, 0x09
SET_CONTROLLER_MODE, SET_INPUT_VEL, SET_LIMITS, CLEAR_ERRORS = 0x0B, 0x0D, 0x0F, 0x18
IDLE, CLOSED_LOOP = 1, 8


def frame(node: int, cmd: int, data: bytes = b"") -> can.Message:
    return can.Message(arbitration_id=node << 5 | cmd, data=data, is_extended_id=False)


def closed_loop(node: int) -> can.Message:
    return frame(node, SET_AXIS_STATE, struct.pack("<I", CLOSED_LOOP))


def input_vel(node: int, vel_rev_s: float, torque_ff: float = 0.0) -> can.Message:
    return frame(node, SET_INPUT_VEL, struct.pack("<ff", vel_rev_s, torque_ff))


def heartbeat_of(msg: can.Message) -> tuple[int, int]:
    """(axis_error, axis_state) of a heartbeat frame."""
    err, state = struct.unpack_from("<IB", msg.data)
    return err, state


def estimates_of(msg: can.Message) -> tuple[float, float]:
    pos, vel = struct.unpack("<ff", msg.data)
    return pos, vel


class Host:
    """The test's end of the bus: sends raw frames, collects what the devices send."""

    def __init__(self, bus: can.BusABC) -> None:
        self.bus = bus
        self.received: list[can.Message] = []

    def send(self, *msgs: can.Message) -> None:
        for m in msgs:
            self.bus.send(m)

    def drain(self) -> list[can.Message]:
        """Every frame waiting now (non-blocking), also appended to `received`."""
        out = []
        while (m := self.bus.recv(0)) is not None:
            out.append(m)
        self.received.extend(out)
        return out

    def of(self, node: int, cmd: int, msgs: list[can.Message] | None = None) -> list[can.Message]:
        src = self.received if msgs is None else msgs
        return [m for m in src if m.arbitration_id == (node << 5 | cmd)]


class LockstepRig:
    """A SimRobot and a Host on a fresh virtual channel."""

    def __init__(self, params: SimParams) -> None:
        channel = f"sim-test-{uuid.uuid4().hex}"
        self.sim_bus = can.Bus(interface="virtual", channel=channel)
        self.host_bus = can.Bus(interface="virtual", channel=channel)
        self.robot = SimRobot(params, self.sim_bus)
        self.host = Host(self.host_bus)

    def step_to(self, t_s: float) -> list[can.Message]:
        """Advance the robot to t_s, then return the frames it sent."""
        self.robot.advance_to(t_s)
        return self.host.drain()

    def close(self) -> None:
        self.host_bus.shutdown()
        self.sim_bus.shutdown()


@pytest.fixture
def make_rig() -> Iterator[Any]:
    rigs: list[LockstepRig] = []

    def make(params: SimParams | None = None) -> LockstepRig:
        rig = LockstepRig(params if params is not None else SimParams())
        rigs.append(rig)
        return rig

    yield make
    for rig in rigs:
        rig.close()


@pytest.fixture
def dbc() -> Any:
    """ODrive's CANSimple DBC (firmware 0.5.6), from the odrive-can package."""
    import cantools

    return cantools.database.load_file(str(DBC_05))


_OUR_THREADS = ("hub-", "sim-realtime")


@pytest.fixture(autouse=True)
def no_leaked_threads() -> Iterator[None]:
    """Every hub/runner thread a test starts must be gone when it ends."""
    yield
    left = [t.name for t in threading.enumerate() if t.name.startswith(_OUR_THREADS) and t.is_alive()]
    assert not left, f"threads left running: {left}"
