"""The emulated CiA 402 velocity drive on CANopen.

`mount` (how it is wired, its EDS), `state_machine` (CiA 402 states and transitions, pure),
`pdo` (PDO maps, mapping rules, TPDOs on SYNC), `heartbeat` (producer and consumer timing),
`dictionary` (canopen's slave side without a bus), `drive` (the device: frames in and out).
"""

from sim_bus.cia402.drive import Cia402DriveSim
from sim_bus.cia402.mount import Cia402Mount
from sim_bus.cia402.state_machine import DriveState
from sim_bus.sampling import SampleFn

__all__ = ["Cia402DriveSim", "Cia402Mount", "DriveState", "SampleFn"]
