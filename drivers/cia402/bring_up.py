"""The CiA 402 drive bring-up: the steps (NMT, SDO writes and reads) and their non-blocking runner.

`bring_up_steps` builds the sequence from the drive's object dictionary (values encoded with
the EDS's data types); `BringUpRunner` sends it one SDO request in flight at a time, advanced
by the SDO answers (`on_answer`) and the port's end-of-cycle hook (`on_end_cycle`, which
retries or fails an unanswered request): it never waits.

Sequence: NMT enter pre-operational; RPDO1 = controlword 0x6040 + target velocity 0x60FF
(asynchronous, type 255, so that a controlword acts when it arrives); TPDO1 = statusword 0x6041
+ modes of operation display 0x6061, TPDO2 = position actual 0x6064 + velocity actual 0x606C,
both transmission type 1 (every SYNC); every other PDO the EDS lists is switched off; modes of
operation 0x6060 (9 csv or 3 pv); quick stop option code 0x605A = 2 (ramp, then SWITCH ON
DISABLED); producer heartbeat 0x1017; consumer heartbeat 0x1016:1 watching the daemon's own
heartbeat; read 0x603F (error code) and 0x6041; NMT start; then, where the EDS lists it, abort
connection option code 0x6007 = 3 (quick stop when the drive loses the daemon: its heartbeat
consumer timed out, or bus-off).

0x6007 is written after NMT start, while the 402 state machine takes its first steps (the RPDO
stream starts at NMT start, `BringUpRunner.operational`): it costs no cycle of arming, and the
drive arms only once it is answered (`Phase.RUNNING`). A refused step (SDO abort) or one left
unanswered after SDO_ATTEMPTS fails the bring-up for good (`Phase.FAILED`): the drive reports it
as a definitive refusal (`DriveStatus.refused`), and only a new request starts over.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Final, Literal

import can
import canopen
from canopen.objectdictionary import ObjectDictionary, ODVariable

from drivers.base import DriveError
from drivers.cia402.frames import (
    COB_RPDO,
    COB_TPDO,
    NMT_ENTER_PRE_OPERATIONAL,
    NMT_START,
    SdoAnswer,
    describe_sdo_abort,
    encode_nmt,
    encode_sdo_download,
    encode_sdo_upload,
    pdo_mapping_entry,
)

__all__ = [
    "ABORT_CONNECTION_OPTION",
    "CONSUMER_TIMEOUT_MS",
    "DEFAULT_EDS_PATH",
    "ERROR_SDO_TIMEOUT",
    "MASTER_NODE_ID",
    "MODE_CODES",
    "SDO_ATTEMPTS",
    "SDO_TIMEOUT_S",
    "BringUpRunner",
    "BringUpStep",
    "Phase",
    "bring_up_steps",
    "load_bring_up",
    "od_var",
]

DEFAULT_EDS_PATH: Final = Path(__file__).resolve().parents[1] / "eds" / "cia402_generic.eds"
MODE_CODES: Final[dict[str, int]] = {"csv": 9, "pv": 3}  # 0x6060 values
MASTER_NODE_ID: Final = 0x7F  # the daemon's heartbeat producer id (0x77F); no drive may use it
CONSUMER_TIMEOUT_MS: Final = 250  # the drives fault if the daemon's heartbeat stops this long
SDO_TIMEOUT_S: Final = 0.3
SDO_ATTEMPTS: Final = 3
QUICK_STOP_OPTION: Final = 2  # 0x605A: slow down on the quick-stop ramp, then SWITCH ON DISABLED
ABORT_CONNECTION_OPTION: Final = 3  # 0x6007: on a lost connection (heartbeat consumer, bus-off): quick stop

PDO_NOT_VALID: Final = 0x8000_0000  # COB-id bit 31
RTR_NOT_ALLOWED: Final = 0x4000_0000  # COB-id bit 30
TRANSMISSION_ASYNC: Final = 255
TRANSMISSION_EVERY_SYNC: Final = 1

# (index, subindex, data type) of every mapped object; the fixed frame layouts of
# drivers.cia402.frames (encode_rpdo, decode_tpdo_status, decode_tpdo_feedback) rely on them.
_UNSIGNED16, _INTEGER8, _INTEGER32 = 0x0006, 0x0002, 0x0004
_RPDO1 = ((0x6040, 0, _UNSIGNED16), (0x60FF, 0, _INTEGER32))
_TPDO1 = ((0x6041, 0, _UNSIGNED16), (0x6061, 0, _INTEGER8))
_TPDO2 = ((0x6064, 0, _INTEGER32), (0x606C, 0, _INTEGER32))
_BITS = {_UNSIGNED16: 16, _INTEGER8: 8, _INTEGER32: 32}

ERROR_SDO_TIMEOUT: Final = 0x0504_0000  # the SDO abort code of a protocol timeout


@dataclass(frozen=True, slots=True)
class BringUpStep:
    """One bring-up action: an NMT command, an expedited SDO write or an SDO read."""

    kind: Literal["nmt", "write", "read"]
    label: str  # what it is for, in messages
    index: int = 0
    subindex: int = 0
    data: bytes = b""  # write: the encoded value; nmt: the command byte

    def frame(self, node_id: int) -> can.Message:
        if self.kind == "nmt":
            return encode_nmt(self.data[0], node_id)
        if self.kind == "write":
            return encode_sdo_download(node_id, self.index, self.subindex, self.data)
        return encode_sdo_upload(node_id, self.index, self.subindex)

    def where(self) -> str:
        return f"0x{self.index:04X}:{self.subindex:02X} ({self.label})"


def od_var(od: ObjectDictionary, index: int, subindex: int) -> ODVariable:
    """The variable index:subindex of `od`; DriveError if the EDS has none."""
    try:
        obj = od[index]
        var = obj if isinstance(obj, ODVariable) else obj[subindex]
    except KeyError:
        raise DriveError(f"the EDS has no object 0x{index:04X}:{subindex:02X}") from None
    assert isinstance(var, ODVariable)
    return var


def bring_up_steps(od: ObjectDictionary, node_id: int, mode: str, heartbeat_ms: int,
                   master_node_id: int = MASTER_NODE_ID, consumer_timeout_ms: int = CONSUMER_TIMEOUT_MS,
                   ) -> list[BringUpStep]:
    """The bring-up sequence for one drive, values encoded with the EDS's data types.

    Raises DriveError when the EDS lacks an object the sequence needs or types one differently.
    """
    steps = [BringUpStep("nmt", "enter pre-operational", data=bytes((NMT_ENTER_PRE_OPERATIONAL,)))]

    def write(index: int, subindex: int, value: int, label: str) -> None:
        var = od_var(od, index, subindex)
        if not var.writable:
            raise DriveError(f"the EDS marks 0x{index:04X}:{subindex:02X} ({label}) read-only")
        steps.append(BringUpStep("write", label, index, subindex, var.encode_raw(value)))

    def pdo(comm: int, mapping: int, cob_id: int, entries: tuple[tuple[int, int, int], ...],
            transmission: int, name: str) -> None:
        for index, subindex, data_type in entries:
            var = od_var(od, index, subindex)
            if var.data_type != data_type:
                raise DriveError(f"the EDS types 0x{index:04X}:{subindex:02X} ({var.name}) as 0x{var.data_type:04X}, "
                                 f"expected 0x{data_type:04X}")
        write(comm, 1, cob_id | PDO_NOT_VALID, f"{name} off while mapping")
        write(mapping, 0, 0, f"{name} mapping cleared")
        for k, (index, subindex, data_type) in enumerate(entries, start=1):
            # The label names the mapped object: a refused entry then says what could not be mapped.
            mapped = f"{name} entry {k} = 0x{index:04X}:{subindex:02X} {od_var(od, index, subindex).name}"
            write(mapping, k, pdo_mapping_entry(index, subindex, _BITS[data_type]), mapped)
        write(mapping, 0, len(entries), f"{name} mapping count")
        write(comm, 2, transmission, f"{name} transmission type")
        write(comm, 1, cob_id, f"{name} on")

    pdo(0x1400, 0x1600, COB_RPDO[0] + node_id, _RPDO1, TRANSMISSION_ASYNC, "RPDO1")
    pdo(0x1800, 0x1A00, (COB_TPDO[0] + node_id) | RTR_NOT_ALLOWED, _TPDO1, TRANSMISSION_EVERY_SYNC, "TPDO1")
    pdo(0x1801, 0x1A01, (COB_TPDO[1] + node_id) | RTR_NOT_ALLOWED, _TPDO2, TRANSMISSION_EVERY_SYNC, "TPDO2")
    # Vendor defaults often map more PDOs (statusword on change, ...): switch off what we do not use.
    for k in (1, 2, 3):
        if 0x1400 + k in od:
            write(0x1400 + k, 1, (COB_RPDO[k] + node_id) | PDO_NOT_VALID, f"RPDO{k + 1} off")
    for k in (2, 3):
        if 0x1800 + k in od:
            write(0x1800 + k, 1, (COB_TPDO[k] + node_id) | PDO_NOT_VALID, f"TPDO{k + 1} off")
    write(0x6060, 0, MODE_CODES[mode], f"modes of operation: {mode}")
    if 0x605A in od:
        write(0x605A, 0, QUICK_STOP_OPTION, "quick stop option code")
    write(0x1017, 0, heartbeat_ms, "producer heartbeat time [ms]")
    if 0x1016 in od:
        write(0x1016, 1, (master_node_id << 16) | consumer_timeout_ms, "consumer heartbeat time")
    if 0x603F in od:
        steps.append(BringUpStep("read", "error code", 0x603F, 0))
    od_var(od, 0x6041, 0)
    steps.append(BringUpStep("read", "statusword", 0x6041, 0))
    steps.append(BringUpStep("nmt", "start", data=bytes((NMT_START,))))
    # After NMT start (see the module docstring): costs no arming cycle.
    if 0x6007 in od:
        write(0x6007, 0, ABORT_CONNECTION_OPTION, "abort connection option code: quick stop")
    return steps


def load_bring_up(name: str, node_id: int, eds: str | Path | None, mode: str, heartbeat_ms: int,
                  master_node_id: int) -> tuple[Path, ObjectDictionary, list[BringUpStep]]:
    """(EDS path, object dictionary, bring-up steps); DriveError naming the drive for an unusable EDS."""
    eds_path = Path(eds) if eds is not None else DEFAULT_EDS_PATH
    try:
        od = canopen.import_od(str(eds_path), node_id)
    except (OSError, ValueError, KeyError) as exc:
        raise DriveError(f"{name}: cannot read EDS {eds_path}: {exc}") from None
    try:
        steps = bring_up_steps(od, node_id, mode, heartbeat_ms, master_node_id)
    except DriveError as exc:
        raise DriveError(f"{name}: node {node_id}: {eds_path}: {exc}") from None
    return eds_path, od, steps


class Phase(Enum):
    """Where a drive's bring-up is."""

    IDLE = "idle"  # nothing sent yet (or a bring-up was abandoned by disable)
    CONFIGURING = "configuring"  # bring-up steps in progress (possibly past NMT start: see `operational`)
    FAILED = "failed"  # a bring-up step was refused or never answered
    RUNNING = "running"  # every step done: NMT start sent (RPDO1 goes out every cycle), the drive may arm


class BringUpRunner:
    """Sends one drive's bring-up steps, one SDO request in flight at a time; never blocks.

    send: puts one frame on the bus. counters: the drive's counters ("bring_ups",
    "sdo_retries", "sdo_unexpected" are counted here). on_read(step, data): the value an SDO
    read step returned. on_failed(): called once the bring-up failed (`failure` is set).
    """

    def __init__(
        self,
        steps: list[BringUpStep],
        node_id: int,
        send: Callable[[can.Message], None],
        counters: dict[str, int],
        on_read: Callable[[BringUpStep, bytes], None],
        on_failed: Callable[[], None],
    ) -> None:
        self.steps = steps
        self.node_id = node_id
        self.phase = Phase.IDLE
        self.failure: tuple[int, str] | None = None  # (code, text) of a failed bring-up
        # NMT start went out in this bring-up: the PDO mapping is valid and the drive operational,
        # so RPDO1 goes out every cycle (also while later steps, or a failure, keep it from arming).
        self.operational = False
        self._send = send
        self._counters = counters
        self._on_read = on_read
        self._on_failed = on_failed
        self._step_k = 0
        self._step_sent_s: float | None = None  # when the pending SDO request went out
        self._step_attempts = 0

    def start(self, now_s: float) -> None:
        """Start (or restart) from the first step; its frames go out now."""
        self._counters["bring_ups"] += 1
        self.phase = Phase.CONFIGURING
        self.failure = None
        self.operational = False  # the first step (enter pre-operational) stops the PDOs
        self._step_k = 0
        self._step_attempts = 0
        self._send_step(now_s)

    def abandon(self) -> None:
        """A bring-up in progress stops where it is (the drive stays pre-operational)."""
        if self.phase is Phase.CONFIGURING:
            self.phase = Phase.IDLE
            self._step_sent_s = None

    def lost(self) -> None:
        """The drive lost its configuration (rebooted, or stopped by someone else): bring up again."""
        self.phase = Phase.IDLE
        self.operational = False

    def on_end_cycle(self, now_s: float) -> None:
        """Retry, or fail after SDO_ATTEMPTS, a request unanswered for SDO_TIMEOUT_S."""
        if self.phase is not Phase.CONFIGURING or self._step_sent_s is None:
            return
        if now_s - self._step_sent_s < SDO_TIMEOUT_S:
            return
        step = self.steps[self._step_k]
        if self._step_attempts >= SDO_ATTEMPTS:
            self._fail(ERROR_SDO_TIMEOUT, f"no SDO answer to {step.kind} {step.where()} "
                                          f"after {SDO_ATTEMPTS} attempts of {SDO_TIMEOUT_S:.1f} s")
            return
        self._counters["sdo_retries"] += 1
        self._send_step(now_s)

    def on_answer(self, answer: SdoAnswer, now_s: float) -> bool:
        """Take one SDO answer; True if it completed the pending step (and the next one went out)."""
        if self.phase is not Phase.CONFIGURING or self._step_sent_s is None:
            self._counters["sdo_unexpected"] += 1
            return False
        step = self.steps[self._step_k]
        if (answer.index, answer.subindex) != (step.index, step.subindex):
            self._counters["sdo_unexpected"] += 1  # a late answer to an earlier attempt
            return False
        if answer.kind == "aborted":
            self._fail(answer.abort_code, f"SDO abort 0x{answer.abort_code:08X} "
                                          f"({describe_sdo_abort(answer.abort_code)}) on {step.kind} {step.where()}")
            return False
        if answer.kind != ("downloaded" if step.kind == "write" else "uploaded"):
            self._counters["sdo_unexpected"] += 1
            return False
        if step.kind == "read":
            self._on_read(step, answer.data)
        self._advance(now_s)
        return True

    def _send_step(self, now_s: float) -> None:
        """Send the current step; NMT commands need no answer, so run on to the next SDO."""
        while self.phase is Phase.CONFIGURING:
            step = self.steps[self._step_k]
            self._send(step.frame(self.node_id))
            if step.kind == "nmt" and step.data[0] == NMT_START:
                self.operational = True
            if step.kind != "nmt":
                self._step_sent_s = now_s
                self._step_attempts += 1
                return
            self._advance(now_s, send=False)

    def _advance(self, now_s: float, *, send: bool = True) -> None:
        self._step_k += 1
        self._step_attempts = 0
        self._step_sent_s = None
        if self._step_k >= len(self.steps):
            self.phase = Phase.RUNNING
        elif send:
            self._send_step(now_s)

    def _fail(self, code: int, text: str) -> None:
        self.phase = Phase.FAILED
        self._step_sent_s = None
        self.failure = (code, f"node {self.node_id}: bring-up failed: {text}")
        self._on_failed()
