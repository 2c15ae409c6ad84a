"""The emulated Basicmicro RoboClaw (packet serial).

`protocol` (packets, CRC16, command table, stream parser; pure), `controller` (one controller
and its motor channels), `robot` (the plant driven by the controllers, reached in-process
byte by byte), `pty_server` (the same robot on a pseudo-terminal in real time).
"""

from sim_bus.roboclaw.controller import ChannelMount, RoboclawControllerSim
from sim_bus.roboclaw.protocol import PacketParser, crc16, request_length
from sim_bus.roboclaw.pty_server import PtyRoboclawServer
from sim_bus.roboclaw.robot import RoboclawSimParams, RoboclawSimRobot

__all__ = [
    "ChannelMount",
    "PacketParser",
    "PtyRoboclawServer",
    "RoboclawControllerSim",
    "RoboclawSimParams",
    "RoboclawSimRobot",
    "crc16",
    "request_length",
]
