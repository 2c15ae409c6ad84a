"""What an ODrive axis knows and does while it arms: its firmware (set, or detected), the 0.6 CAN
watchdog set-up, which heartbeats may confirm closed loop, and the error text. Non-blocking.

`OdriveAxis` hands `BringUp` every heartbeat, Get_Version, Get_Error and TxSdo payload and calls
`step(now_s)` from its frame handlers and once per control cycle; `step` returns the frames to
send (the Get_Version probe, RxSdo writes and reads, Get_Error requests). It never blocks and
never sends by itself.

Rules (docs/drives.md §3, §4, §6):
- Until the firmware is known nothing arms, and `codec` is None (the axis then sends only
  messages that mean the same on both firmwares).
- 0.5: a heartbeat taken in after the arming request confirms it, as it always did.
- 0.6: the heartbeat has no sequence number, so only one that arrives more than one heartbeat
  period after Set_Axis_State is trusted; Procedure_Result is not waited on (0.6.11 reports
  BUSY all through CLOSED_LOOP_CONTROL): state and error bits decide.
- 0.6 errors: a heartbeat with error bits asks once for Get_Error, whose active errors and
  disarm reason then show in the error text.
- A detection or watchdog set-up failure shows as an error code above 32 bits
  (ERROR_FIRMWARE_UNKNOWN, ERROR_WATCHDOG_SETUP) with a text that says what was seen and
  what to set, so the start-up failure names it.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Final, Literal

import can

from drivers.can_port import CanPort
from drivers.odrive.bus_watch import CanopenWatch, watch_for
from drivers.odrive.codec06 import (
    CMD_GET_ERROR,
    CODEC_06,
    PROCEDURE_BUSY,
    PROCEDURE_SUCCESS,
    VersionInfo,
    describe_odrive_error,
    procedure_result_name,
)
from drivers.odrive.codecs import codec_for
from drivers.odrive.detect import FirmwareDetector
from drivers.odrive.endpoints import FlatEndpoints, WatchdogSetup
from drivers.odrive.frames import CMD_GET_VERSION, AxisState, Codec, Firmware
from drivers.odrive.messages import request_frame

__all__ = ["ERROR_FIRMWARE_UNKNOWN", "ERROR_WATCHDOG_SETUP", "BringUp", "FirmwareSetting", "VersionRequest"]

_LOG = logging.getLogger("drivers.odrive")

FirmwareSetting = Literal["0.5", "0.6", "auto"]
VersionRequest = Literal["rtr", "empty"]

ERROR_FIRMWARE_UNKNOWN: Final = 1 << 32  # above any u32 heartbeat error: set by this driver, not the drive
ERROR_WATCHDOG_SETUP: Final = 1 << 33


class BringUp:
    """The firmware, watchdog and arming rules of one axis (see the module docstring)."""

    def __init__(self, name: str, node_id: int, port: CanPort, *, firmware: FirmwareSetting,
                 version_request: VersionRequest, watchdog_timeout_s: float | None,
                 flat_endpoints: FlatEndpoints | str | Path | None, heartbeat_period_s: float) -> None:
        if firmware not in ("0.5", "0.6", "auto"):
            raise ValueError(f"{name}: firmware must be \"0.5\", \"0.6\" or \"auto\", got {firmware!r}")
        if version_request not in ("rtr", "empty"):
            raise ValueError(f"{name}: version_request must be \"rtr\" or \"empty\", got {version_request!r}")
        if not heartbeat_period_s > 0.0:
            raise ValueError(f"{name}: heartbeat_period_s must be > 0, got {heartbeat_period_s!r}")
        self.name = name
        self.node_id = node_id
        self.remote_requests = version_request == "rtr"
        self.heartbeat_period_s = heartbeat_period_s
        self.codec: Codec | None = None if firmware == "auto" else codec_for(firmware)
        self.detector: FirmwareDetector | None = None
        self.watch: CanopenWatch | None = None
        if firmware != "0.5":
            self.detector = FirmwareDetector(node_id, expected=None if firmware == "auto" else firmware)
            self.watch = watch_for(port)
        self.watchdog = _watchdog_setup(name, node_id, firmware, watchdog_timeout_s, flat_endpoints)
        self.failure: str | None = None
        self._failure_code = 0
        self._started = False
        self._state_request_s: float | None = None
        self._last_heartbeat_s: float | None = None
        self._heartbeat_interval_s = 0.0
        self._procedure_result: int | None = None
        self._get_error: tuple[int, int] | None = None  # (active_errors, disarm_reason), 0.6
        self._error_requested_for = 0
        self._outbox: list[can.Message] = []
        self._logged: set[str] = set()
        self._reported: tuple[object, ...] = (self.codec, None, None if self.watchdog is None else "idle")

    # --- input ----------------------------------------------------------------------------
    def start(self, now_s: float) -> None:
        """An arming attempt starts at now_s: detection begins (the arming frames follow once the
        firmware is known; `arming_sent` says when)."""
        self._started = True
        self._state_request_s = None
        if self.failure is not None:  # a new attempt: detect again, set the watchdog up again
            self.failure, self._failure_code = None, 0
        if self.detector is not None:
            self.detector.start(now_s)
            if self.detector.firmware is None:
                self.codec = None
        if self.watchdog is not None:
            self.watchdog.state = "idle"

    def arming_sent(self, now_s: float) -> None:
        """Set_Axis_State CLOSED_LOOP_CONTROL was sent at now_s: 0.6 heartbeats are trusted one period later."""
        self._state_request_s = now_s

    def on_heartbeat(self, data: bytes, now_s: float) -> None:
        if self._last_heartbeat_s is not None and now_s > self._last_heartbeat_s:
            self._heartbeat_interval_s = now_s - self._last_heartbeat_s
        self._last_heartbeat_s = now_s
        if self.detector is not None:
            self.detector.on_heartbeat(data, now_s)

    def on_version(self, version: VersionInfo, now_s: float) -> None:
        if self.detector is not None:
            self.detector.on_version(version, now_s)

    def on_get_error(self, active: int, disarm_reason: int) -> None:
        self._get_error = (active, disarm_reason)

    def on_tx_sdo(self, endpoint_id: int, value: bytes, now_s: float) -> None:
        if self.watchdog is not None:
            self.watchdog.on_tx_sdo(endpoint_id, value, now_s)

    # --- progress -------------------------------------------------------------------------
    @property
    def settled(self) -> bool:
        """Nothing left to step: firmware decided, watchdog set up (or failed), nothing to send."""
        detecting = self.detector is not None and self.detector.started and not self.detector.done
        wd = self.watchdog
        setting_up = wd is not None and self._started and self.failure is None and wd.state not in ("done", "failed")
        return not (detecting or setting_up or self._outbox)

    def step(self, now_s: float) -> tuple[bool, list[can.Message]]:
        """Advance to now_s: (whether the firmware, a failure or the watchdog state changed, frames to send)."""
        frames, self._outbox = self._outbox, []
        det = self.detector
        if det is not None and det.failure is not None and self.failure is None and det.firmware is None:
            self.codec = None  # a late Get_Version reply contradicted a 0.5 decision
            self._fail(ERROR_FIRMWARE_UNKNOWN, f"firmware detection failed: {det.failure}; set "
                       f"drives.{self.name}.firmware to \"0.5\" or \"0.6\" by hand")
        if det is not None and det.started and not det.done:
            if det.step(now_s, self.watch.seen if self.watch is not None else None):
                frames.append(request_frame(self.node_id, CMD_GET_VERSION, remote=self.remote_requests))
            if det.failure is not None:
                self._fail(ERROR_FIRMWARE_UNKNOWN, f"firmware detection failed: {det.failure}; set "
                           f"drives.{self.name}.firmware to \"0.5\" or \"0.6\" by hand")
            elif det.firmware is not None and self.codec is None:
                self.codec = codec_for(det.firmware)
            if det.done and det.failure is None:
                self._log_once("firmware", logging.INFO, det.describe())
        frames += self._step_watchdog(now_s)
        # Compared with what the last step reported: a TxSdo handed in since then may have finished the set-up.
        now_known = (self.codec, self.failure, None if self.watchdog is None else self.watchdog.state)
        changed, self._reported = now_known != self._reported, now_known
        return changed, frames

    def _step_watchdog(self, now_s: float) -> list[can.Message]:
        wd, codec, det = self.watchdog, self.codec, self.detector
        if wd is None or codec is None or self.failure is not None or not self._started:
            return []
        frames: list[can.Message] = []
        if codec.firmware == "0.5":
            self._fail(ERROR_WATCHDOG_SETUP, f"watchdog set-up failed: the drive runs firmware 0.5, which has no "
                       f"endpoint access over CAN; unset drives.{self.name}.watchdog_timeout_s and configure the "
                       "watchdog with odrivetool")
            return []
        if wd.state == "idle":
            if det is not None and not det.done:
                return []  # the version is still being read: flat_endpoints.json is checked against it
            frames = wd.start(now_s, det.version if det is not None else None)
        elif wd.state in ("settling", "reading"):
            frames = wd.step(now_s)
        if wd.failure is not None:
            self._fail(ERROR_WATCHDOG_SETUP, f"watchdog set-up failed: {wd.failure}")
        elif wd.done:
            self._log_once("watchdog", logging.INFO,
                           f"CAN watchdog enabled on the drive with a {wd.timeout_s:g} s timeout (read back)")
        return frames

    def _fail(self, code: int, text: str) -> None:
        self.failure, self._failure_code = text, code
        _LOG.error("%s: node %d: %s", self.name, self.node_id, text)

    def _log_once(self, key: str, level: int, text: str) -> None:
        if key not in self._logged:
            self._logged.add(key)
            _LOG.log(level, "%s: node %d: %s", self.name, self.node_id, text)

    # --- judging heartbeats ----------------------------------------------------------------
    def judge_heartbeat(self, data: bytes, recv_s: float) -> tuple[bool, bool]:
        """(ok: closed loop and no error, may_arm: this heartbeat may confirm the arming request)."""
        codec = self.codec
        if codec is None or self.failure is not None:
            return False, False
        hb = codec.decode_heartbeat(data)
        self._procedure_result = hb.procedure_result
        if codec.firmware == "0.6":
            self._ask_for_errors(hb.axis_error)
        ok = hb.axis_state == AxisState.CLOSED_LOOP_CONTROL and hb.axis_error == 0
        ready = self.watchdog is None or self.watchdog.done
        return ok, ready and self._trusted(codec.firmware, recv_s)

    def _trusted(self, firmware: Firmware, recv_s: float) -> bool:
        if firmware == "0.5":
            return True  # the caller only judges heartbeats taken in after the request
        request_s = self._state_request_s
        period_s = max(self.heartbeat_period_s, self._heartbeat_interval_s)
        return request_s is not None and recv_s > request_s + period_s

    def _ask_for_errors(self, axis_error: int) -> None:
        """Request Get_Error once per new set of error bits (sent at the next step)."""
        if axis_error == 0:
            self._error_requested_for, self._get_error = 0, None
        elif axis_error != self._error_requested_for:
            self._error_requested_for, self._get_error = axis_error, None
            self._outbox.append(request_frame(self.node_id, CMD_GET_ERROR, remote=self.remote_requests))

    # --- what the status shows ----------------------------------------------------------
    def error(self, axis_error: int) -> tuple[int, str]:
        """(error_code, error_text) for the status, given the latest heartbeat's error bits."""
        if self.failure is not None:
            return self._failure_code, self.failure
        codec = self.codec
        if codec is None:
            pending = "firmware not detected yet"
            return axis_error, pending if axis_error == 0 else f"error bits 0x{axis_error:08X}, {pending}"
        if axis_error == 0:
            return 0, ""
        text = codec.describe_error(axis_error)
        result = self._procedure_result
        if result is not None and result not in (PROCEDURE_SUCCESS, PROCEDURE_BUSY):
            text += f", procedure result {procedure_result_name(result)}"
        if self._get_error is not None:
            active, disarm_reason = self._get_error
            text += (f" (active: {describe_odrive_error(active) or 'none'}; "
                     f"disarm reason: {describe_odrive_error(disarm_reason) or 'none'})")
        return axis_error, text

    def state_name(self, state: int) -> str:
        # The 0.6 table names every 0.5 state with the same value, and 0.6's extra ones.
        return (self.codec or CODEC_06).state_name(state)

    def describe(self) -> str:
        """Firmware, hardware and watchdog as far as known, e.g. "ODrive S1 (hardware 5.2.0), firmware 0.6.10"."""
        text = self.detector.describe() if self.detector is not None else "ODrive firmware 0.5.x (configured)"
        wd = self.watchdog
        if wd is not None and wd.done:
            text += f", CAN watchdog {wd.timeout_s:g} s"
        return text

    def clear_errors_frame(self) -> can.Message:
        """Clear_Errors of the known firmware; while detecting the one-byte form (identify 0) both read alike."""
        return (self.codec or CODEC_06).encode_clear_errors(self.node_id)


def _watchdog_setup(name: str, node_id: int, firmware: FirmwareSetting, timeout_s: float | None,
                    flat_endpoints: FlatEndpoints | str | Path | None) -> WatchdogSetup | None:
    if timeout_s is None:
        return None
    if firmware == "0.5":
        raise ValueError(f"{name}: watchdog_timeout_s needs firmware 0.6 (0.5 has no endpoint access over CAN)")
    if flat_endpoints is None:
        raise ValueError(f"{name}: watchdog_timeout_s needs flat_endpoints (the drive's flat_endpoints.json)")
    endpoints = flat_endpoints if isinstance(flat_endpoints, FlatEndpoints) else FlatEndpoints.load(flat_endpoints)
    return WatchdogSetup(node_id, endpoints, timeout_s)
