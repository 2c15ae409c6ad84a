"""The emulated ODrive's measurement answers (Get_Iq, Get_Temperature, Get_Bus_Voltage_Current,
Get_Torques, Get_Powers), written from ODrive's DBCs for 0.5.6 and 0.6.10 (pure).

Every answer is 8 bytes, two little-endian f32 (the DBC's first signal at bit 0, the second at bit 32):
  0x14 Get_Iq: Iq_Setpoint [A], Iq_Measured [A]                 (0.5.6 and 0.6.10)
  0x15 Get_Temperature: FET_Temperature [°C], Motor_Temperature [°C]   (0.6.10 only: in 0.5.6 the
       id is Get_Sensorless_Estimates, which the emulator does not answer)
  0x17 Get_Bus_Voltage_Current: Bus_Voltage [V], Bus_Current [A] (0.5.6 and 0.6.10)
  0x1C Get_Torques: Torque_Target [Nm], Torque_Estimate [Nm]      (0.6.10 only)
  0x1D Get_Powers: Electrical_Power [W], Mechanical_Power [W]      (0.6.10 only)

The numbers come from a small electrical model of the emulator's own (no real motor's): while
armed the motor holds a viscous load torque proportional to its speed, torque = viscous * speed;
Iq = torque / torque constant (setpoint = measured: an ideal current loop); mechanical power =
torque * speed; electrical power = mechanical + the copper loss 1.5 * Iq² * R; bus current =
electrical power / bus voltage. Idle: no torque, no current, no power. Temperatures are constant.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Final

CMD_GET_IQ: Final = 0x14
CMD_GET_TEMPERATURE: Final = 0x15
CMD_GET_BUS_VOLTAGE_CURRENT: Final = 0x17
CMD_GET_TORQUES: Final = 0x1C
CMD_GET_POWERS: Final = 0x1D
ANSWERED_0_5: Final = frozenset({CMD_GET_IQ, CMD_GET_BUS_VOLTAGE_CURRENT})
ANSWERED_0_6: Final = frozenset({CMD_GET_IQ, CMD_GET_TEMPERATURE, CMD_GET_BUS_VOLTAGE_CURRENT, CMD_GET_TORQUES,
                                 CMD_GET_POWERS})

_FF = struct.Struct("<ff")


@dataclass(frozen=True, slots=True)
class ElectricalModel:
    """The emulator's electrical figures (defaults: a small hub motor on a 24 V supply)."""

    bus_voltage_v: float = 24.0  # what Get_Bus_Voltage_Current reports [V]
    torque_constant_nm_a: float = 0.08  # [Nm/A]
    viscous_nm_per_rev_s: float = 0.01  # load torque per motor speed [Nm/(rev/s)]
    phase_resistance_ohm: float = 0.2
    fet_temperature_c: float = 32.0
    motor_temperature_c: float = 28.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.bus_voltage_v) and self.bus_voltage_v > 0.0):
            raise ValueError(f"bus_voltage_v must be > 0, got {self.bus_voltage_v}")


DEFAULT_ELECTRICAL: Final = ElectricalModel()


def answered(cmd: int, is_06: bool) -> bool:
    """True when the emulated firmware (0.6 if is_06, else 0.5) answers a request on command id cmd."""
    return cmd in (ANSWERED_0_6 if is_06 else ANSWERED_0_5)


def measurement_payload(cmd: int, model: ElectricalModel, motor_speed_rev_s: float, armed: bool) -> bytes:
    """The 8-byte answer to request `cmd` at this motor speed [motor rev/s] (ValueError for any other id)."""
    torque_nm = model.viscous_nm_per_rev_s * motor_speed_rev_s if armed else 0.0
    iq_a = torque_nm / model.torque_constant_nm_a
    mechanical_w = torque_nm * motor_speed_rev_s * 2.0 * math.pi
    electrical_w = mechanical_w + 1.5 * iq_a * iq_a * model.phase_resistance_ohm
    if cmd == CMD_GET_IQ:
        return _FF.pack(iq_a, iq_a)
    if cmd == CMD_GET_TEMPERATURE:
        return _FF.pack(model.fet_temperature_c, model.motor_temperature_c)
    if cmd == CMD_GET_BUS_VOLTAGE_CURRENT:
        return _FF.pack(model.bus_voltage_v, electrical_w / model.bus_voltage_v)
    if cmd == CMD_GET_TORQUES:
        return _FF.pack(torque_nm, torque_nm)
    if cmd == CMD_GET_POWERS:
        return _FF.pack(electrical_w, mechanical_w)
    raise ValueError(f"command 0x{cmd:02X} is not a measurement the emulator answers")
