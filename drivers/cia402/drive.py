"""One CiA 402 drive over CANopen driving one wheel, as a `drivers.base.WheelDrive`.

Wire protocol: CiA 301 (NMT, SYNC, SDO, PDO, EMCY, heartbeat) with the CiA 402 drive profile,
on the same python-can bus (`CanPort`) as everything else. The object dictionary comes from
the drive's EDS/DCF through `canopen.import_od`; the default is the generic CiA 402 EDS shipped
in drivers/eds/. Velocities (0x60FF, 0x606C) are in position units per second, i.e. encoder
counts/s, and positions (0x6064) in counts; `counts_per_rev` (per motor turn), `gear_ratio`
(motor turns per wheel turn) and `direction` convert them to wheel rad and rad/s.

Bring-up (`request_enable`): the non-blocking sequence of `drivers.cia402.bring_up`, advanced by
frame handlers and the port's end-of-cycle hook, one SDO request in flight at a time. Then the
402 state machine is stepped one controlword per cycle (`drivers.cia402.state`) to OPERATION
ENABLED.

In the loop: `set_wheel_speed` writes RPDO1 (controlword + target); the per-port end-of-cycle
hook (`drivers.cia402.link`) sends the daemon's heartbeat and SYNC.

A reboot (boot-up frame, NMT state no longer OPERATIONAL) shows in `status().rebooted`.
Faults: an EMCY frame, a statusword in FAULT or a missing heartbeat show in `status()`
(error_code = the EMCY code, error_text names the node, state = the 402 state) and the core's
supervisor takes its fault path. A fault reset (one rising edge of controlword bit 7) is only
sent after `request_enable`, i.e. on arming at start-up and on the reset command.
`disable` sends quick stop then disable voltage at once. A failed bring-up (SDO abort, or no
answer after every retry) is reported first, as a definitive refusal (`status().refused`, the
abort code as error_code, the text naming node, object and the abort code's meaning).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Final

import can

from drivers.base import DriveStatus, WheelFeedback
from drivers.can_port import BadFrame, CanPort, FrameHandler
from drivers.cia402.arguments import check_arguments
from drivers.cia402.bring_up import (
    DEFAULT_EDS_PATH,
    MASTER_NODE_ID,
    MODE_CODES,
    BringUpRunner,
    BringUpStep,
    Phase,
    load_bring_up,
    od_var,
)
from drivers.cia402.frames import (
    COB_EMCY,
    COB_HEARTBEAT,
    COB_SDO_TX,
    COB_TPDO,
    NMT_STATE_BOOT_UP,
    NMT_STATE_OPERATIONAL,
    decode_emcy,
    decode_heartbeat,
    decode_sdo_answer,
    decode_tpdo_feedback,
    decode_tpdo_status,
    describe_emcy,
    encode_rpdo,
    nmt_state_name,
)
from drivers.cia402.link import link_for
from drivers.cia402.state import (
    CW_DISABLE_VOLTAGE,
    CW_FAULT_RESET,
    CW_QUICK_STOP,
    Goal,
    State402,
    decode_state,
    next_controlword,
)
from drivers.common import STATUS_BEFORE_CONTACT, CounterUnwrapper, EnableLatch

__all__ = ["DEFAULT_EDS_PATH", "ERROR_GENERIC", "Cia402Drive"]

ERROR_GENERIC: Final = 0x1000  # EMCY "generic error": FAULT seen without any EMCY or 0x603F code
_INT32_MIN, _INT32_MAX = -(1 << 31), (1 << 31) - 1
_COUNTER_NAMES: Final = ("bad_frames", "heartbeats", "status_frames", "feedback_frames", "emcy_frames",
                         "sdo_answers", "sdo_retries", "sdo_unexpected", "send_failures", "bring_ups")


class Cia402Drive:
    """One CiA 402 drive (one wheel); implements `drivers.base.WheelDrive`. Never blocks."""

    def __init__(
        self,
        name: str,
        port: CanPort,
        node_id: int,
        *,
        eds: str | Path | None = None,
        mode: str = "csv",
        counts_per_rev: int = 4096,
        gear_ratio: float = 1.0,
        direction: int = 1,
        heartbeat_ms: int = 100,
        master_node_id: int = MASTER_NODE_ID,
        clock: Callable[[], float] | None = None,
    ) -> None:
        """Load the EDS, build the bring-up sequence and register this node's ids on `port`.

        name: the wheel, "right" or "left". node_id: 1..127 (not master_node_id).
        eds: the vendor's EDS/DCF path (default: the generic CiA 402 EDS shipped here).
        mode: "csv" (cyclic synchronous velocity) or "pv" (profile velocity).
        counts_per_rev: 0x6064 units per motor turn; velocities are in these units per second.
        gear_ratio: motor turns per wheel turn (> 0). direction: +1, or -1 if mirrored.
        heartbeat_ms: the drive's producer heartbeat period written to 0x1017 [ms].
        clock: if given, stamps outgoing frames for the port's frame log [s].
        Raises ValueError for bad arguments and DriveError for an unusable EDS.
        """
        # wheel rad per count, and counts per wheel rad (direction included)
        self._scaling = check_arguments(name, node_id, mode, counts_per_rev, gear_ratio, direction, heartbeat_ms,
                                         master_node_id)
        self.eds_path, self.object_dictionary, self.steps = load_bring_up(name, node_id, eds, mode, heartbeat_ms,
                                                                           master_node_id)
        self.name = name
        self.node_id = node_id
        self.mode = mode
        self.mode_code = MODE_CODES[mode]
        self.counts_per_rev = counts_per_rev
        self.gear_ratio = self._scaling.gear_ratio
        self.direction = direction
        self._port = port
        self._clock = clock
        self.counters: dict[str, int] = dict.fromkeys(_COUNTER_NAMES, 0)
        self._bring_up = BringUpRunner(self.steps, node_id, self._send, self.counters, self._take_read,
                                       self._on_bring_up_failed)
        self._init_state()
        self.link = link_for(port, master_node_id)
        self._register(port)
        self.link.drives.append(self)

    def _init_state(self) -> None:
        """Nothing heard, nothing requested: the state before the first frame."""
        self._goal = Goal.DISABLED
        self._enable = EnableLatch()
        self._reset_edge_pending = False  # one rising edge of bit 7 to send
        self._clear_errors_on_ok = False  # a non-FAULT statusword after request_enable clears EMCY
        self._last_controlword = CW_DISABLE_VOLTAGE
        self._statusword: int | None = None
        self._state402 = State402.UNKNOWN
        self._mode_display: int | None = None
        self._nmt_state: int | None = None
        self._nmt_confirmed = False  # a heartbeat said OPERATIONAL since NMT start
        self._emcy: tuple[int, int] | None = None  # latched (code, error register)
        self._error_code_603f = 0
        self._alive_stamp_s: float | None = None
        self._position = CounterUnwrapper(32, signed=True)  # 0x6064 is an i32 that wraps
        self._origin_counts: int | None = None  # the first position: angles count from it
        self._feedback: WheelFeedback | None = None
        self._status: DriveStatus = STATUS_BEFORE_CONTACT
        self._target_counts_s = 0
        self._rebooted = ""  # what showed a reboot since the last request_enable (brought up again then)

    def _register(self, port: CanPort) -> None:
        """Register this node's receive ids on `port`; none stays registered if one is taken."""
        node_id = self.node_id
        ids: dict[int, FrameHandler] = {
            COB_TPDO[0] + node_id: self._on_tpdo_status,
            COB_TPDO[1] + node_id: self._on_tpdo_feedback,
            COB_SDO_TX + node_id: self._on_sdo_answer,
            COB_HEARTBEAT + node_id: self._on_heartbeat,
            COB_EMCY + node_id: self._on_emcy,
        }
        registered: list[int] = []
        try:
            for can_id, handler in ids.items():
                port.register(can_id, handler)
                registered.append(can_id)
        except ValueError:
            for can_id in registered:
                port.unregister(can_id)
            raise

    # --- WheelDrive ------------------------------------------------------------------------
    def request_enable(self, now_s: float) -> None:
        """Bring the drive up if it is not running yet, then step it to OPERATION ENABLED.

        Also the reset path: a drive in FAULT gets one fault-reset edge, and errors latched
        from EMCY frames are cleared by the first non-FAULT statusword after this call.
        `status().armed` becomes true once a statusword taken in after this call reports
        OPERATION ENABLED with the requested mode and no EMCY is latched.
        """
        self._goal = Goal.ENABLED
        self._enable.request()
        self._reset_edge_pending = True
        self._clear_errors_on_ok = True
        self._target_counts_s, self._rebooted = 0, ""
        if self._bring_up.phase is not Phase.RUNNING and self._bring_up.phase is not Phase.CONFIGURING:
            self._start_bring_up(now_s)
        self._refresh_status()

    def set_wheel_speed(self, wheel_speed_rad_s: float, now_s: float) -> None:
        """Write RPDO1: this cycle's controlword and the target [counts/s] = w * cpr * gear * dir / 2π.

        The target is 0 unless the drive is armed. Raises ValueError for a non-finite speed.
        """
        if not math.isfinite(wheel_speed_rad_s):
            raise ValueError(f"{self.name}: wheel speed must be finite, got {wheel_speed_rad_s!r}")
        counts = round(self._scaling.to_motor(wheel_speed_rad_s))
        self._target_counts_s = max(_INT32_MIN, min(_INT32_MAX, counts)) if self._enable.armed else 0
        if not self._bring_up.operational:
            return  # no valid RPDO mapping yet (and a pre-operational drive ignores PDOs)
        cw = next_controlword(self._state402, self._goal, self._last_controlword, self._reset_edge_pending)
        if cw & CW_FAULT_RESET:
            self._reset_edge_pending = False  # one edge per request
        self._send_rpdo(cw, self._target_counts_s)

    def feedback(self) -> WheelFeedback | None:
        """Latest wheel angle [rad] (from the first reading), speed [rad/s] and receive time [s]."""
        return self._feedback

    def status(self) -> DriveStatus:
        """armed, the 402 state (or bring-up phase), error code and text naming the node, heartbeat time."""
        return self._status

    def disable(self, now_s: float) -> None:
        """Target 0 with quick stop, then disable voltage (SWITCH ON DISABLED), both sent now.

        A bring-up in progress is abandoned (the drive stays pre-operational).
        """
        self._goal = Goal.DISABLED
        self._reset_edge_pending = False
        self._enable.drop()
        self._target_counts_s = 0
        self._bring_up.abandon()
        if self._bring_up.operational:
            self._send_rpdo(CW_QUICK_STOP, 0)
            self._send_rpdo(CW_DISABLE_VOLTAGE, 0)
        self._refresh_status()

    def forget_commands(self) -> None:
        """Nothing to drop: every frame is sent when it is made; none waits in a queue here."""

    # --- extras ------------------------------------------------------------------------------
    @property
    def state402(self) -> State402:
        """The 402 state of the latest statusword (UNKNOWN before the first)."""
        return self._state402

    @property
    def statusword(self) -> int | None:
        return self._statusword

    @property
    def bring_up_done(self) -> bool:
        return self._bring_up.phase is Phase.RUNNING

    def on_end_cycle(self, now_s: float) -> None:
        """Called by the port's cycle hook before SYNC: retries or fails an unanswered SDO request."""
        self._bring_up.on_end_cycle(now_s)

    # --- bring-up ----------------------------------------------------------------------------
    def _start_bring_up(self, now_s: float) -> None:
        self._nmt_confirmed = False
        self._statusword = None
        self._state402 = State402.UNKNOWN
        self._mode_display = None
        self._last_controlword = CW_DISABLE_VOLTAGE
        self._bring_up.start(now_s)

    def _on_bring_up_failed(self) -> None:
        # Failed after NMT start: the RPDOs go on, walking the drive back to SWITCH ON DISABLED.
        self._goal = Goal.DISABLED
        self._enable.drop()
        self._refresh_status()

    def _on_sdo_answer(self, msg: can.Message, now_s: float) -> None:
        try:
            answer = decode_sdo_answer(msg.data)
        except BadFrame:
            self.counters["bad_frames"] += 1
            raise
        self.counters["sdo_answers"] += 1
        self._alive(now_s)
        if self._bring_up.on_answer(answer, now_s):
            self._refresh_status()

    def _take_read(self, step: BringUpStep, data: bytes) -> None:
        var = od_var(self.object_dictionary, step.index, step.subindex)
        try:
            value = var.decode_raw(data)
        except Exception:  # a wrong length for the EDS type: keep going without the value
            self.counters["bad_frames"] += 1
            return
        if not isinstance(value, int):
            return
        if step.index == 0x603F:
            self._error_code_603f = value
        elif step.index == 0x6041:
            self._take_statusword(value)

    # --- frame handlers ----------------------------------------------------------------------
    def _on_tpdo_status(self, msg: can.Message, now_s: float) -> None:
        try:
            statusword, mode = decode_tpdo_status(msg.data)
        except BadFrame:
            self.counters["bad_frames"] += 1
            raise
        self.counters["status_frames"] += 1
        self._mode_display = mode
        self._take_statusword(statusword)

    def _take_statusword(self, statusword: int) -> None:
        self._statusword = statusword
        state = self._state402 = decode_state(statusword)
        if state is State402.FAULT or state is State402.FAULT_REACTION_ACTIVE:
            if self._enable.armed:
                # Faulted while running: stay down until the next request_enable.
                self._goal = Goal.DISABLED
                self._enable.drop()
            # While arming, the goal stays ENABLED: a requested reset edge goes out with the next
            # RPDO, and if the drive leaves FAULT the steps toward OPERATION ENABLED follow.
        else:
            # The drive is not in FAULT: a reset asked for by request_enable is not needed any more
            # (and must not fire at a later fault: resets only follow an explicit request).
            self._reset_edge_pending = False
            if self._clear_errors_on_ok:
                self._clear_errors_on_ok = False
                self._emcy = None
                self._error_code_603f = 0
            ok = (state is State402.OPERATION_ENABLED and self._emcy is None
                  and self._mode_display in (None, self.mode_code))
            may_arm = self._goal is Goal.ENABLED and self._bring_up.phase is Phase.RUNNING
            if self._enable.update(ok, may_arm=may_arm):
                # Fell out of OPERATION ENABLED by itself: re-arm deliberately only.
                self._goal = Goal.DISABLED
        self._refresh_status()

    def _on_tpdo_feedback(self, msg: can.Message, now_s: float) -> None:
        try:
            position, velocity = decode_tpdo_feedback(msg.data)
        except BadFrame:
            self.counters["bad_frames"] += 1
            raise
        self.counters["feedback_frames"] += 1
        counts = self._position.update(position)
        if self._origin_counts is None:
            self._origin_counts = counts
        self._feedback = WheelFeedback(
            angle_rad=self._scaling.to_wheel(counts - self._origin_counts),
            speed_rad_s=self._scaling.to_wheel(velocity),
            stamp_s=now_s,
        )

    def _on_heartbeat(self, msg: can.Message, now_s: float) -> None:
        try:
            nmt_state = decode_heartbeat(msg.data)
        except BadFrame:
            self.counters["bad_frames"] += 1
            raise
        self.counters["heartbeats"] += 1
        self._nmt_state = nmt_state
        self._alive(now_s)
        if self._bring_up.operational:
            if nmt_state == NMT_STATE_OPERATIONAL:
                self._nmt_confirmed = True
            elif nmt_state == NMT_STATE_BOOT_UP or self._nmt_confirmed:
                # Rebooted or stopped by someone else: the mapping is gone; bring up again on reset.
                self._rebooted = ("boot-up frame" if nmt_state == NMT_STATE_BOOT_UP
                                  else f"heartbeat {nmt_state_name(nmt_state)} after OPERATIONAL")
                self._position.rebase_next()  # 0x6064 restarted: the angle goes on, no jump
                self._bring_up.lost()
                self._goal = Goal.DISABLED
                self._statusword = None
                self._state402 = State402.UNKNOWN
                self._enable.drop()
        elif self._bring_up.phase is Phase.CONFIGURING and nmt_state == NMT_STATE_BOOT_UP:
            self._start_bring_up(now_s)  # booted while we configured it: start over
        self._refresh_status()

    def _on_emcy(self, msg: can.Message, now_s: float) -> None:
        try:
            code, register = decode_emcy(msg.data)
        except BadFrame:
            self.counters["bad_frames"] += 1
            raise
        self.counters["emcy_frames"] += 1
        self._alive(now_s)
        if code == 0:
            self._emcy = None  # "error reset / no error"
        else:
            self._emcy = (code, register)
            if self._enable.armed:
                self._goal = Goal.DISABLED
            self._enable.drop()
        self._refresh_status()

    # --- internals ---------------------------------------------------------------------------
    def _alive(self, now_s: float) -> None:
        self._alive_stamp_s = now_s

    def _send_rpdo(self, controlword: int, target_counts_s: int) -> None:
        self._last_controlword = controlword
        self._send(encode_rpdo(self.node_id, controlword, target_counts_s))

    def _send(self, msg: can.Message) -> None:
        if self._clock is not None:
            msg.timestamp = self._clock()
        if not self._port.send(msg):
            self.counters["send_failures"] += 1

    def _state_name(self) -> str:
        if self._bring_up.phase is Phase.FAILED:
            return "BRING_UP_FAILED"
        if self._statusword is not None:
            name = self._state402.name
            if self._mode_display is not None and self._mode_display != self.mode_code \
                    and self._state402 is State402.OPERATION_ENABLED:
                name += f" (mode {self._mode_display}, expected {self.mode_code})"
            return name
        if self._bring_up.phase is Phase.CONFIGURING:
            return "CONFIGURING"
        if self._nmt_state is not None:
            return nmt_state_name(self._nmt_state)
        return "UNKNOWN"

    def _error(self) -> tuple[int, str]:
        node = f"node {self.node_id}"
        if self._bring_up.failure is not None:  # a refused bring-up is the root cause of what follows
            return self._bring_up.failure
        if self._emcy is not None:
            code, register = self._emcy
            return code, f"{node}: EMCY 0x{code:04X} ({describe_emcy(code)}), error register 0x{register:02X}"
        if self._state402 in (State402.FAULT, State402.FAULT_REACTION_ACTIVE):
            if self._error_code_603f:
                code = self._error_code_603f
                return code, f"{node}: FAULT, error code 0x{code:04X} ({describe_emcy(code)}) in 0x603F"
            return ERROR_GENERIC, f"{node}: FAULT (statusword 0x{self._statusword or 0:04X}), no EMCY received"
        return 0, ""

    def _refresh_status(self) -> None:
        code, text = self._error()
        armed = self._enable.armed and code == 0
        self._status = DriveStatus(armed=armed, state=self._state_name(), error_code=code, error_text=text,
                                   alive_stamp_s=self._alive_stamp_s, refused=self._bring_up.failure is not None,
                                   rebooted=self._rebooted)
