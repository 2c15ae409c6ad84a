"""With `firmware: auto`, nothing configures or arms an ODrive axis before its firmware is detected.

The daemon (lock-step, the full stack) brings up two emulated axes; a plain python-can `virtual`
bus on the same channel logs every frame in the order it crossed the bus. For each node, the
only host frames before the detection had its evidence are Get_Version requests and one zero
speed (Set_Input_Vel 0: the same frame on both firmwares; it stops an axis an earlier run left
turning and configures nothing): on 0.6 the
first configuring frame follows the node's Get_Version reply; on 0.5 it follows the probe
timeout after the request (node 0, whose Get_Version id is CANopen NMT, is never probed: its
0.5 heartbeat layout decides).
"""

from __future__ import annotations

from pathlib import Path

import can
import pytest

from wmr_drive.config import load
from wmr_drive.core.state_machine_types import State
from wmr_drive.tools.lockstep import LockstepSession

REPO = Path(__file__).resolve().parents[2]
GET_VERSION, HEARTBEAT, GET_ERROR, TX_SDO, ENCODER, SET_INPUT_VEL = 0x00, 0x01, 0x03, 0x05, 0x09, 0x0D
# Ids on which an axis sends data (cyclic or as replies); the host's requests on them carry none.
DEVICE_CMDS = {GET_VERSION, HEARTBEAT, GET_ERROR, TX_SDO, ENCODER, 0x14, 0x15, 0x17, 0x1C, 0x1D}


def _from_host(msg: can.Message) -> bool:
    """A request (RTR or no data: an axis never sends either), or data on an id the axis does not send on."""
    if msg.is_remote_frame or len(msg.data) == 0:
        return True
    return msg.arbitration_id & 0x1F not in DEVICE_CMDS


def _bring_up(*overrides: str) -> tuple[list[tuple[float, can.Message]], LockstepSession]:
    """Run the daemon until it leaves STARTING; every frame on the bus with the cycle time it was seen by."""
    cfg = load(REPO / "config" / "sim.yaml", ["telemetry.enabled=false", *overrides])
    frames: list[tuple[float, can.Message]] = []
    with LockstepSession(cfg) as session:
        watch = can.Bus(interface="virtual", channel=session.robot.bus.channel_id)  # type: ignore[attr-defined]
        try:
            while session.core.state == State.STARTING and session.t_s < 3.0:
                t = session.step()
                while (msg := watch.recv(0)) is not None:
                    frames.append((t, msg))
            assert session.core.state != State.STARTING, "the drives did not arm within 3 s"
            session.run_for(0.2)
        finally:
            watch.shutdown()
    return frames, session


def _first_configuring(frames: list[tuple[float, can.Message]], node: int) -> int:
    """Index of the first host frame to `node` that is neither a Get_Version request nor zero speed
    (Set_Input_Vel 0, the same frame on 0.5 and 0.6: it stops an axis, it configures nothing)."""
    for i, (_, msg) in enumerate(frames):
        cmd = msg.arbitration_id & 0x1F
        zero_speed = cmd == SET_INPUT_VEL and bytes(msg.data) == bytes(8)
        if msg.arbitration_id >> 5 == node and _from_host(msg) and cmd != GET_VERSION and not zero_speed:
            return i
    raise AssertionError(f"node {node}: no configuring frame at all")


@pytest.mark.parametrize("node", [0, 1])
def test_on_0_6_every_configuring_frame_follows_the_nodes_get_version_reply(node: int) -> None:
    frames, _ = _bring_up("sim.odrive_firmware='0.6'", "sim.odrive_fw_version=[0, 6, 10]")
    first = _first_configuring(frames, node)
    replies = [i for i, (_, m) in enumerate(frames)
               if m.arbitration_id == node << 5 | GET_VERSION and len(m.data) == 8 and not _from_host(m)]
    requests = [i for i, (_, m) in enumerate(frames) if m.arbitration_id == node << 5 | GET_VERSION and _from_host(m)]
    assert requests and replies, f"node {node}: Get_Version was never asked or answered"
    assert requests[0] < replies[0] < first
    names = {frames[first][1].arbitration_id & 0x1F}
    assert names <= {0x0B, 0x18, 0x0D, 0x0F, 0x07}  # the arming sequence begins only then
    if node == 0:  # probed only after listening for CANopen traffic (its Get_Version id is NMT's 0x000)
        assert frames[requests[0]][0] >= 0.5


def test_on_0_5_node_1_is_probed_and_configured_only_after_the_probe_timeout() -> None:
    frames, _ = _bring_up()
    first = _first_configuring(frames, 1)
    requests = [i for i, (_, m) in enumerate(frames) if m.arbitration_id == 1 << 5 | GET_VERSION and _from_host(m)]
    assert requests and requests[0] < first
    assert frames[first][0] - frames[requests[0]][0] >= 0.1 - 1e-9  # DEFAULT_PROBE_TIMEOUT_S, no reply from 0.5


def test_on_0_5_node_0_is_never_probed_and_configured_only_after_its_heartbeat_layout_was_seen() -> None:
    # Here the simulator's first heartbeat precedes the daemon's first cycle; the unit tests ask to arm before it.
    frames, _ = _bring_up()
    first = _first_configuring(frames, 0)
    assert not any(m.arbitration_id == 0x000 for _, m in frames)  # never a frame on the NMT id
    heartbeats = [i for i, (_, m) in enumerate(frames) if m.arbitration_id == 0 << 5 | HEARTBEAT]
    assert heartbeats and heartbeats[0] < first


def test_a_mixed_pair_0_6_on_node_0_and_0_5_on_node_1_arms_and_each_waits_for_its_own_detection() -> None:
    frames, session = _bring_up("sim.odrive_firmware={right: '0.6', left: '0.5'}")
    assert session.core.state != State.STARTING
    first0, first1 = _first_configuring(frames, 0), _first_configuring(frames, 1)
    reply0 = next(i for i, (_, m) in enumerate(frames) if m.arbitration_id == 0x000 and len(m.data) == 8)
    assert reply0 < first0
    assert frames[first1][0] >= 0.1 - 1e-9  # 0.5 decided by the probe timeout, not by node 0's reply
