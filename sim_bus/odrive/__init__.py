"""The emulated ODrive 0.5 axis: its CANSimple frame codec (`protocol`) and the axis (`axis`)."""

from sim_bus.odrive.axis import AxisMount, AxisSettings, OdriveAxisSim
from sim_bus.odrive.protocol import ODRIVE_0_5_ERRORS, ODRIVE_0_6_ERRORS, AxisErrorBits

__all__ = [
    "ODRIVE_0_5_ERRORS",
    "ODRIVE_0_6_ERRORS",
    "AxisErrorBits",
    "AxisMount",
    "AxisSettings",
    "OdriveAxisSim",
]
