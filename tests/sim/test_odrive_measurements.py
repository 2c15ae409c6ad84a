"""The emulated ODrive's measurement answers (Get_Iq, Get_Temperature, Get_Bus_Voltage_Current,
Get_Torques, Get_Powers), checked against the DBCs the `odrive_can` package ships (via cantools),
then with that package's own client driving the emulated 0.6 axis."""

from __future__ import annotations

import asyncio
import math
import threading
import uuid
from pathlib import Path
from typing import Any

import can
import pytest

from sim_bus.odrive.axis import AxisMount, AxisSettings, OdriveAxisSim
from sim_bus.odrive.axis06 import Odrive06Mount, OdriveAxis06Sim
from sim_bus.odrive.measurements import ElectricalModel
from sim_bus.robot import SimParams
from sim_bus.runner import RealtimeSim
from tests.sim.conftest import closed_loop

pytestmark = pytest.mark.realtime  # the third-party client test runs the emulated axis in real time
cantools = pytest.importorskip("cantools")
odrive_can = pytest.importorskip("odrive_can")
DBC_DIR = Path(odrive_can.__file__).parent / "dbc"
NODE = 3
GET_IQ, GET_TEMPERATURE, GET_BUS, GET_TORQUES, GET_POWERS = 0x14, 0x15, 0x17, 0x1C, 0x1D
NAMES = {GET_IQ: "Get_Iq", GET_TEMPERATURE: "Get_Temperature", GET_BUS: "Get_Bus_Voltage_Current",
         GET_TORQUES: "Get_Torques", GET_POWERS: "Get_Powers"}


def _dbc(version: str) -> Any:
    return cantools.database.load_file(str(DBC_DIR / f"odrive-cansimple-{version}.dbc"))


def _decode(db: Any, cmd: int, data: bytes) -> dict[str, float]:
    msg = db.get_message_by_frame_id(NODE << 5 | cmd)
    assert msg.name == f"Axis{NODE}_{NAMES[cmd]}"
    decoded: dict[str, float] = msg.decode(data)
    return decoded


def _armed_06(speed_rad_s: float, bus_voltage_v: float = 24.0) -> OdriveAxis06Sim:
    axis = OdriveAxis06Sim("right", Odrive06Mount(node_id=NODE, gear_ratio=2.0, direction=-1),
                           AxisSettings(electrical=ElectricalModel(bus_voltage_v=bus_voltage_v)))
    axis.sample = lambda: (0.0, speed_rad_s)
    axis.handle_frame(NODE << 5 | 0x07, bytes(closed_loop(NODE).data), 0.0)
    assert axis.armed
    return axis


def _request(axis: OdriveAxis06Sim | OdriveAxisSim, cmd: int, *, remote: bool = True) -> list[tuple[int, bytes]]:
    axis.handle_frame(NODE << 5 | cmd, b"", 0.01, is_remote_frame=remote)
    return axis.take_replies()


def test_0_6_answers_each_measurement_in_the_0_6_10_dbc_layout() -> None:
    db = _dbc("0.6.10")
    speed_rad_s = 2.0 * math.pi  # one wheel turn per second: 2 motor rev/s backwards (gear 2, direction -1)
    axis = _armed_06(speed_rad_s, bus_voltage_v=23.5)
    answers = {cmd: _request(axis, cmd) for cmd in NAMES}
    assert all(len(replies) == 1 and replies[0][0] == NODE << 5 | cmd for cmd, replies in answers.items())
    values = {cmd: _decode(db, cmd, replies[0][1]) for cmd, replies in answers.items()}
    bus = values[GET_BUS]
    assert bus["Bus_Voltage"] == pytest.approx(23.5)
    torques = values[GET_TORQUES]
    assert torques["Torque_Estimate"] == pytest.approx(torques["Torque_Target"]) and torques["Torque_Estimate"] < 0.0
    assert values[GET_IQ]["Iq_Measured"] == pytest.approx(torques["Torque_Estimate"] / 0.08, rel=1e-6)
    powers = values[GET_POWERS]
    # torque and speed both negative: the motor delivers power; electrical = mechanical + copper loss
    assert 0.0 < powers["Mechanical_Power"] < powers["Electrical_Power"]
    assert bus["Bus_Current"] == pytest.approx(powers["Electrical_Power"] / 23.5, rel=1e-6)
    assert 0.0 < values[GET_TEMPERATURE]["FET_Temperature"] < 100.0
    assert axis.counters["requests"] == len(NAMES)


def test_an_idle_axis_reports_the_bus_voltage_and_no_current() -> None:
    db = _dbc("0.6.10")
    axis = OdriveAxis06Sim("right", Odrive06Mount(node_id=NODE), AxisSettings())
    (reply,) = _request(axis, GET_BUS, remote=False)  # an empty data frame is a request on 0.6 too
    assert _decode(db, GET_BUS, reply[1]) == {"Bus_Voltage": 24.0, "Bus_Current": 0.0}


def test_a_measurement_frame_with_payload_is_another_nodes_answer_not_a_request() -> None:
    axis = OdriveAxis06Sim("right", Odrive06Mount(node_id=NODE), AxisSettings())
    axis.handle_frame(NODE << 5 | GET_BUS, bytes(8), 0.0)
    assert axis.take_replies() == [] and axis.counters["foreign"] == 1


def test_0_5_answers_iq_and_bus_voltage_in_the_0_5_6_layout_and_nothing_it_lacks() -> None:
    db = _dbc("0.5.6")
    axis = OdriveAxisSim("right", AxisMount(node_id=NODE), AxisSettings(electrical=ElectricalModel(bus_voltage_v=12.0)))
    (bus,) = _request(axis, GET_BUS)
    assert _decode(db, GET_BUS, bus[1])["Bus_Voltage"] == pytest.approx(12.0)
    (iq,) = _request(axis, GET_IQ)
    assert _decode(db, GET_IQ, iq[1]) == {"Iq_Setpoint": 0.0, "Iq_Measured": 0.0}
    # 0.5.6's 0x15 is Get_Sensorless_Estimates, and it has no Get_Torques / Get_Powers: unanswered
    assert db.get_message_by_frame_id(NODE << 5 | GET_TEMPERATURE).name.endswith("Get_Sensorless_Estimates")
    for cmd in (GET_TEMPERATURE, GET_TORQUES, GET_POWERS):
        assert _request(axis, cmd) == []


def test_sim_robot_sends_a_0_5_answer_at_once_and_the_config_sets_the_voltage(make_rig: Any) -> None:
    rig = make_rig(SimParams(bus_voltage_v=18.0))
    rig.step_to(0.0)
    rig.host.send(can.Message(arbitration_id=0 << 5 | GET_BUS, is_remote_frame=True, is_extended_id=False))
    out = rig.step_to(0.001)  # between cyclic frames: only the answer
    assert [m.arbitration_id for m in out] == [GET_BUS]
    assert _decode_any(_dbc("0.5.6"), out[0]) == pytest.approx(18.0)


def _decode_any(db: Any, msg: can.Message) -> float:
    value: float = db.decode_message(msg.arbitration_id, bytes(msg.data))["Bus_Voltage"]
    return value


def test_the_config_key_reaches_the_simulator() -> None:
    from wmr_drive.backends.registry import backend_for
    from wmr_drive.config import load

    cfg = load(str(Path(__file__).resolve().parents[2] / "config" / "sim.yaml"), ["sim.bus_voltage_v=19.5"])
    params = backend_for(cfg).sim_params()  # type: ignore[attr-defined]
    assert params.bus_voltage_v == 19.5
    sim = load(str(Path(__file__).resolve().parents[2] / "config" / "sim.yaml"), []).sim
    assert sim is not None and sim.bus_voltage_v == 24.0


def test_the_odrive_can_client_reads_the_emulated_0_6_axis() -> None:
    """odrive_can 2.1's ODriveCAN used to wait in vain for Get_Bus_Voltage_Current and Get_Iq."""
    from odrive_can.odrive import ODriveCAN

    channel = f"odrive-can-{uuid.uuid4().hex}"
    sim_bus = can.Bus(interface="virtual", channel=channel)
    client_bus = can.Bus(interface="virtual", channel=channel)
    params = SimParams(right_axis=Odrive06Mount(node_id=0), left_axis=Odrive06Mount(node_id=1, direction=-1),
                       bus_voltage_v=22.0)
    from sim_bus.robot import SimRobot

    robot = SimRobot(params, sim_bus)
    results: dict[str, dict[str, float]] = {}

    async def talk() -> None:
        drv = ODriveCAN(axis_id=1, can_bus=client_bus)
        await drv.start()
        try:
            results["bus"] = await drv.get_bus_voltage_current()
            results["iq"] = await drv.get_iq()
        finally:
            drv.stop()

    with RealtimeSim(robot):
        thread_error: list[BaseException] = []

        def run() -> None:
            try:
                asyncio.run(talk())
            except BaseException as exc:
                thread_error.append(exc)

        t = threading.Thread(target=run)
        t.start()
        t.join(10.0)
    sim_bus.shutdown()
    client_bus.shutdown()
    assert not thread_error, thread_error
    assert results["bus"]["Bus_Voltage"] == pytest.approx(22.0)
    assert results["iq"]["Iq_Measured"] == 0.0
