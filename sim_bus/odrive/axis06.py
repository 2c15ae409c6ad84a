"""One emulated ODrive axis running firmware 0.6.x (Pro, S1, Micro), written from the 0.6 protocol.

Device side only, no bus and no clock, with the same surface as the 0.5 axis (`OdriveAxisSim`)
so that `sim_bus.robot.SimRobot` drives either, plus `take_replies()`: the answers to requests
(Get_Version, Get_Error, TxSdo), which SimRobot sends. Never imports `drivers`: the frames come
from `sim_bus.odrive.protocol06`, written from ODrive's DBC for 0.6.10.

Behaviour (simplifications of the closed-source firmware, chosen and documented here):
- Errors: `active_errors` and `disarm_reason` (ODriveError); the heartbeat carries their OR.
  An error disarms the axis (IDLE, setpoint 0), latches its bits in disarm_reason and sets
  procedure_result DISARMED; Clear_Errors clears both (an injected fault still in force latches
  again) and sets procedure_result SUCCESS. Estop (0x02) disarms with ESTOP_REQUESTED in
  disarm_reason; the watchdog disarms with WATCHDOG_TIMER_EXPIRED in both.
- Closed loop is refused (procedure_result DISARMED) while an error is latched or the control
  mode is not VELOCITY. While in closed loop, firmware 0.6.11+ reports procedure_result BUSY
  (0.6.10 and older: SUCCESS).
- Watchdog: `axis0.config.enable_watchdog` and `axis0.config.watchdog_timeout`, written over
  RxSdo (initially enabled iff the settings' watchdog_timeout_s > 0). It is fed by setpoints
  (Set_Input_Vel/Pos/Torque) and Set_Axis_State, not by requests, Clear_Errors, Set_Limits or
  SDO (unconfirmed on the real firmware: a host must stream setpoints); it runs while armed.
- Requests (remote frame, or data frame without payload) on 0x000 and 0x003 are answered with
  Get_Version (the configured product line and firmware; not before 0.6.9, as a third-party
  note reports for 0.6.6: unconfirmed) and Get_Error; RxSdo reads answer
  with TxSdo, writes to writable endpoints take effect and, on 0.6.11+, are confirmed by a
  TxSdo without value (there is no sequence number). Unknown endpoints are counted, unanswered.
- Requests for Get_Iq (0x14), Get_Temperature (0x15), Get_Bus_Voltage_Current (0x17),
  Get_Torques (0x1C) and Get_Powers (0x1D) are answered as the 0.6.10 DBC lays them out, from
  `sim_bus.odrive.measurements` (the bus voltage is the settings' `electrical.bus_voltage_v`);
  the emulator sends none of them cyclically (their rates default to 0 on the firmware too).
- Velocity control, VEL_RAMP, Set_Limits clamping: as the 0.5 axis. Clear_Errors with
  identify 1 counts an identify (the LED would blink).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from sim_bus import mounting
from sim_bus.odrive import protocol06 as p6
from sim_bus.odrive.axis import AxisCommon, AxisMount, AxisSettings
from sim_bus.odrive.endpoints06 import ENABLE_WATCHDOG, VEL_LIMIT, WATCHDOG_TIMEOUT, SimEndpoint, endpoints_for
from sim_bus.odrive.measurements import answered
from sim_bus.odrive.protocol import (
    CONTROL_MODE_VELOCITY,
    INPUT_MODE_PASSTHROUGH,
    INPUT_MODE_VEL_RAMP,
    MAX_CONTROL_MODE,
    MAX_INPUT_MODE,
    STATE_CLOSED_LOOP_CONTROL,
    STATE_IDLE,
    STATE_NAMES,
    arbitration_id,
    decode_u32,
    decode_u32_pair,
)

_Handler = Callable[[bytes, float], bool]


@dataclass(frozen=True, slots=True)
class Odrive06Mount(AxisMount):
    """An axis on a 0.6 board: the wiring of `AxisMount`, and what Get_Version reports."""

    product: str = "s1"  # "pro", "s1" or "micro"
    fw_version: tuple[int, int, int] = (0, 6, 10)

    def __post_init__(self) -> None:
        AxisMount.__post_init__(self)
        if self.product not in p6.PRODUCT_LINES:
            raise ValueError(f"product must be one of {sorted(p6.PRODUCT_LINES)}, got {self.product!r}")
        if len(self.fw_version) != 3 or not all(0 <= v <= 255 for v in self.fw_version):
            raise ValueError(f"fw_version must be three bytes, got {self.fw_version!r}")


def _clamp(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


class OdriveAxis06Sim(AxisCommon):
    """The protocol state of one emulated 0.6 axis."""

    mount: Odrive06Mount

    def __init__(self, name: str, mount: Odrive06Mount, settings: AxisSettings | None = None,
                 fault_bits: int = p6.OdriveError.DRV_FAULT) -> None:
        self.name = name
        self.mount = mount
        self.settings = settings if settings is not None else AxisSettings()
        self.fault_bits = fault_bits
        self._direction, self._gear_ratio = mount.direction, mount.gear_ratio  # read per encoder frame
        node = mount.node_id
        self.heartbeat_id = arbitration_id(node, p6.CMD_HEARTBEAT)
        self.encoder_id = arbitration_id(node, p6.CMD_GET_ENCODER_ESTIMATES)
        self.endpoints: dict[int, SimEndpoint] = endpoints_for(mount.fw_version)
        self.axis_state = STATE_IDLE
        self.active_errors = 0
        self.disarm_reason = 0
        self.procedure_result = p6.ProcedureResult.SUCCESS
        self.control_mode = CONTROL_MODE_VELOCITY
        self.input_mode = INPUT_MODE_PASSTHROUGH
        self.input_vel_rev_s = 0.0
        self.vel_setpoint_rev_s = 0.0
        self.vel_limit_rev_s = self.settings.vel_limit_rev_s
        self.current_limit_a = self.settings.current_limit_a
        self.watchdog_timeout_s = self.settings.watchdog_timeout_s
        self.watchdog_enabled = self.watchdog_timeout_s > 0.0
        self.last_feed_s = 0.0
        self.t_s = 0.0
        self._fault_active = False
        self._pos_origin_rev = 0.0  # where pos_estimate reads 0 [motor rev] (moved by a reboot)
        self._replies: list[tuple[int, bytes]] = []
        self.counters: dict[str, int] = dict.fromkeys((
            "frames", "bad_length", "non_finite", "bad_value", "unsupported", "foreign", "vel_ignored",
            "closed_loop_refused", "watchdog_trips", "requests", "sdo_reads", "sdo_writes", "sdo_unknown",
            "identify"), 0)
        self._handlers: dict[int, _Handler] = {
            p6.CMD_ESTOP: self._on_estop,
            p6.CMD_CLEAR_ERRORS: self._on_clear_errors,
            p6.CMD_SET_AXIS_STATE: self._on_set_axis_state,
            p6.CMD_SET_CONTROLLER_MODE: self._on_set_controller_mode,
            p6.CMD_SET_INPUT_VEL: self._on_set_input_vel,
            p6.CMD_SET_LIMITS: self._on_set_limits,
            p6.CMD_RX_SDO: self._on_rx_sdo,
        }

    # --- state ---------------------------------------------------------------------------
    @property
    def armed(self) -> bool:
        return self.axis_state == STATE_CLOSED_LOOP_CONTROL

    @property
    def axis_error(self) -> int:
        """What the heartbeat reports: active_errors | disarm_reason."""
        return self.active_errors | self.disarm_reason

    @property
    def state_name(self) -> str:
        return STATE_NAMES.get(self.axis_state, str(self.axis_state))

    @property
    def wheel_command_rad_s(self) -> float:
        """What the motor drives the wheel at now [wheel rad/s]; 0 unless armed."""
        return mounting.wheel_speed_rad_s(self.mount, self.vel_setpoint_rev_s) if self.armed else 0.0

    @property
    def fault_active(self) -> bool:
        return self._fault_active

    def set_fault(self, active: bool) -> None:
        """Injected fault (`fault_bits`, DRV_FAULT by default): while active it is (re)asserted."""
        self._fault_active = active
        if active and (not (self.active_errors & self.fault_bits) or self.armed):
            self.raise_error(self.fault_bits)

    def raise_error(self, bits: int, *, active: bool = True) -> None:
        """The axis trips on `bits` (ODriveError): disarm, latch them in disarm_reason (and active_errors)."""
        if active:
            self.active_errors |= bits
        self.disarm_reason |= bits
        self.procedure_result = p6.ProcedureResult.DISARMED
        self._disarm()

    def _disarm(self) -> None:
        self.axis_state = STATE_IDLE
        self.input_vel_rev_s = 0.0
        self.vel_setpoint_rev_s = 0.0

    # --- time ----------------------------------------------------------------------------
    def _watchdog_running(self) -> bool:
        return self.armed and self.watchdog_enabled and self.watchdog_timeout_s > 0.0

    def next_event_s(self) -> float:
        """When the axis changes by itself next (the watchdog expiry) [s], inf if never."""
        return self.last_feed_s + self.watchdog_timeout_s if self._watchdog_running() else math.inf

    def update(self, t_s: float) -> None:
        """Advance the axis to t_s [s]: watchdog, velocity ramp."""
        dt = t_s - self.t_s
        if dt < 0.0:
            return
        self.t_s = t_s
        if self._watchdog_running() and t_s >= self.last_feed_s + self.watchdog_timeout_s - 1e-12:
            self.counters["watchdog_trips"] += 1
            self.raise_error(p6.OdriveError.WATCHDOG_TIMER_EXPIRED)
        if not self.armed:
            return
        target = _clamp(self.input_vel_rev_s, self.vel_limit_rev_s)
        if self.input_mode == INPUT_MODE_VEL_RAMP:
            self.vel_setpoint_rev_s += _clamp(target - self.vel_setpoint_rev_s, self.settings.vel_ramp_rate_rev_s2 * dt)
        else:
            self.vel_setpoint_rev_s = target

    # --- frames in -----------------------------------------------------------------------
    def addressed(self, arbitration_id: int, is_extended_id: bool = False) -> bool:
        return not is_extended_id and (arbitration_id >> 5) == self.mount.node_id

    def handle_frame(self, arbitration_id: int, data: bytes, t_s: float, *, is_extended_id: bool = False,
                     is_remote_frame: bool = False) -> bool:
        """Apply one received frame at time t_s [s]; False if it is not addressed to this axis."""
        if not self.addressed(arbitration_id, is_extended_id):
            return False
        cmd = arbitration_id & 0x1F
        if (is_remote_frame or not data) and (cmd in p6.REQUEST_CMDS or answered(cmd, is_06=True)):
            self.counters["requests"] += 1
            self._answer(cmd)
            return True
        if is_remote_frame or cmd in p6.DEVICE_TO_HOST_CMDS or cmd in p6.REQUEST_CMDS:
            self.counters["foreign"] += 1  # requests for what we do not answer, or another node's replies
            return True
        lengths = p6.PAYLOAD_LENGTHS.get(cmd)
        if lengths is not None and len(data) not in lengths:
            self.counters["bad_length"] += 1
            return True
        handler = self._handlers.get(cmd)
        if handler is None:
            if cmd in p6.SETPOINT_CMDS:
                self._feed(t_s)  # Set_Input_Pos/Torque: setpoints of other modes, they still feed
            self.counters["unsupported"] += 1
        elif handler(data, t_s):
            self.counters["frames"] += 1
        return True

    def _answer(self, cmd: int) -> None:
        node = self.mount.node_id
        if cmd == p6.CMD_GET_VERSION and self.mount.fw_version < p6.FIRST_VERSION_REPLY:
            return  # an older 0.6 keeps quiet (as reported for 0.6.6; unconfirmed)
        if answered(cmd, is_06=True):
            self._replies.append(self.measurement_reply(cmd))
            return
        if cmd == p6.CMD_GET_VERSION:
            payload = p6.encode_version(p6.PRODUCT_LINES[self.mount.product], self.mount.fw_version)
        else:
            payload = p6.encode_errors(self.active_errors, self.disarm_reason)
        self._replies.append((arbitration_id(node, cmd), payload))

    def take_replies(self) -> list[tuple[int, bytes]]:
        """The answers due since the last call, as (arbitration id, payload); SimRobot sends them."""
        replies, self._replies = self._replies, []
        return replies

    def _feed(self, t_s: float) -> None:
        self.last_feed_s = t_s

    def _on_estop(self, data: bytes, t_s: float) -> bool:
        self.raise_error(p6.OdriveError.ESTOP_REQUESTED, active=False)
        return True

    def _on_clear_errors(self, data: bytes, t_s: float) -> bool:
        if data[:1] == b"\x01":
            self.counters["identify"] += 1
        self.active_errors = 0
        self.disarm_reason = 0
        self.procedure_result = p6.ProcedureResult.SUCCESS
        if self._fault_active:
            self.set_fault(True)  # the injected fault is still there: it latches again
        return True

    def _on_set_axis_state(self, data: bytes, t_s: float) -> bool:
        self._feed(t_s)
        requested = decode_u32(data)
        if requested == STATE_IDLE:
            self._disarm()
        elif requested == STATE_CLOSED_LOOP_CONTROL:
            self._enter_closed_loop()
        else:
            self.counters["unsupported"] += 1
        return True

    def _enter_closed_loop(self) -> None:
        if self.armed:
            return
        if self.axis_error != 0 or self.control_mode != CONTROL_MODE_VELOCITY:
            self.counters["closed_loop_refused"] += 1
            self.procedure_result = p6.ProcedureResult.DISARMED
            return
        self._disarm()  # zero input and setpoint, then arm
        self.axis_state = STATE_CLOSED_LOOP_CONTROL
        busy = self.mount.fw_version >= (0, 6, 11)
        self.procedure_result = p6.ProcedureResult.BUSY if busy else p6.ProcedureResult.SUCCESS

    def _on_set_controller_mode(self, data: bytes, t_s: float) -> bool:
        control_mode, input_mode = decode_u32_pair(data)
        if control_mode > MAX_CONTROL_MODE or input_mode > MAX_INPUT_MODE:
            self.counters["bad_value"] += 1
            return False
        self.control_mode, self.input_mode = control_mode, input_mode
        if control_mode != CONTROL_MODE_VELOCITY:
            self.input_vel_rev_s = self.vel_setpoint_rev_s = 0.0
        return True

    def _on_set_input_vel(self, data: bytes, t_s: float) -> bool:
        pair = self._finite_pair(data)
        if pair is None:
            return False
        vel = pair[0]
        self._feed(t_s)
        if self.armed and self.control_mode == CONTROL_MODE_VELOCITY:
            self.input_vel_rev_s = vel
            if self.input_mode != INPUT_MODE_VEL_RAMP:
                self.vel_setpoint_rev_s = _clamp(vel, self.vel_limit_rev_s)
        else:
            self.counters["vel_ignored"] += 1
        return True

    def _on_set_limits(self, data: bytes, t_s: float) -> bool:
        return self._apply_limits(data)

    def _on_rx_sdo(self, data: bytes, t_s: float) -> bool:
        try:
            opcode, endpoint_id, value = p6.decode_sdo_request(data)
        except ValueError:
            self.counters["bad_length"] += 1
            return False
        endpoint = self.endpoints.get(endpoint_id)
        if endpoint is None or opcode not in (p6.SDO_READ, p6.SDO_WRITE):
            self.counters["sdo_unknown"] += 1
            return False
        reply_id = arbitration_id(self.mount.node_id, p6.CMD_TX_SDO)
        if opcode == p6.SDO_READ:
            self.counters["sdo_reads"] += 1
            self._replies.append((reply_id, p6.encode_sdo_reply(endpoint_id, endpoint.pack(self._read(endpoint)))))
            return True
        written = endpoint.unpack(value)
        if not endpoint.writable or written is None or not self._write(endpoint, written, t_s):
            self.counters["bad_value"] += 1
            return False
        self.counters["sdo_writes"] += 1
        if self.mount.fw_version >= (0, 6, 11):
            self._replies.append((reply_id, p6.encode_sdo_reply(endpoint_id, b"")))  # the write confirmation
        return True

    def _read(self, endpoint: SimEndpoint) -> float | bool:
        values: dict[str, float | bool] = {
            ENABLE_WATCHDOG: self.watchdog_enabled,
            WATCHDOG_TIMEOUT: self.watchdog_timeout_s,
            VEL_LIMIT: self.vel_limit_rev_s,
            "axis0.config.can.node_id": self.mount.node_id,
            "axis0.config.can.heartbeat_msg_rate_ms": 100,
            "vbus_voltage": self.settings.electrical.bus_voltage_v,
        }
        return values[endpoint.path]

    def _write(self, endpoint: SimEndpoint, value: float | bool, t_s: float) -> bool:
        if endpoint.path == ENABLE_WATCHDOG:
            self.watchdog_enabled = bool(value)
            self._feed(t_s)  # enabling starts the timer afresh
        elif not (isinstance(value, float) and math.isfinite(value) and value >= 0.0):
            return False
        elif endpoint.path == WATCHDOG_TIMEOUT:
            self.watchdog_timeout_s = value
        else:  # VEL_LIMIT
            self.vel_limit_rev_s = value
        return True

    # --- frames out ----------------------------------------------------------------------
    def heartbeat_payload(self) -> bytes:
        """Heartbeat (0x01), 8 bytes as the 0.6.10 DBC lays them out."""
        return p6.encode_heartbeat(self.axis_error, self.axis_state, self.procedure_result, True)

    def reboot(self, wheel_motor_position_rev: float, wheel_speed_rad_s: float = 0.0) -> None:
        """Restart as after a power cycle: IDLE, no active error, no disarm reason, power-up
        settings, pos_estimate 0 here (the plant's motor position now, gear applied, direction not)."""
        self._disarm()
        self.active_errors = 0
        self.disarm_reason = 0  # RAM state: a power cycle forgets why it last disarmed
        self.procedure_result = p6.ProcedureResult.SUCCESS
        self.control_mode = CONTROL_MODE_VELOCITY
        self.input_mode = INPUT_MODE_PASSTHROUGH
        self.vel_limit_rev_s = self.settings.vel_limit_rev_s
        self.current_limit_a = self.settings.current_limit_a
        self.watchdog_timeout_s = self.settings.watchdog_timeout_s
        self.watchdog_enabled = self.watchdog_timeout_s > 0.0
        self.counters["reboots"] = self.counters.get("reboots", 0) + 1
        if self._fault_active:
            self.set_fault(True)  # the injected error is still there after the restart
        self._pos_origin_rev = mounting.motor_position_rev(self.mount, wheel_motor_position_rev)
