"""CANopen CiA 402 drives: `frames` (CiA 301 frames and PDOs, pure), `state` (the 402 state
machine, pure), `bring_up` (the configuration steps and their runner), `link` (the daemon's
heartbeat and SYNC per port) and `drive` (`Cia402Drive`, one wheel)."""

from drivers.cia402.bring_up import (
    CONSUMER_TIMEOUT_MS,
    DEFAULT_EDS_PATH,
    ERROR_SDO_TIMEOUT,
    MASTER_NODE_ID,
    MODE_CODES,
    SDO_ATTEMPTS,
    SDO_TIMEOUT_S,
    BringUpStep,
    bring_up_steps,
)
from drivers.cia402.drive import ERROR_GENERIC, Cia402Drive
from drivers.cia402.frames import decode_tpdo_feedback, decode_tpdo_status, encode_rpdo
from drivers.cia402.link import MASTER_HEARTBEAT_PERIOD_S
from drivers.cia402.state import Goal, State402

__all__ = [
    "CONSUMER_TIMEOUT_MS",
    "DEFAULT_EDS_PATH",
    "ERROR_GENERIC",
    "ERROR_SDO_TIMEOUT",
    "MASTER_HEARTBEAT_PERIOD_S",
    "MASTER_NODE_ID",
    "MODE_CODES",
    "SDO_ATTEMPTS",
    "SDO_TIMEOUT_S",
    "BringUpStep",
    "Cia402Drive",
    "Goal",
    "State402",
    "bring_up_steps",
    "decode_tpdo_feedback",
    "decode_tpdo_status",
    "encode_rpdo",
]
