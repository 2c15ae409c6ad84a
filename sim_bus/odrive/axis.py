"""One emulated ODrive axis speaking CANSimple (firmware 0.5.x framing), written from the spec.

This is the device side only, with no bus and no clock of its own: `handle_frame` takes one
received frame (arbitration id, payload, the simulated time), `update` advances the axis to a
time (watchdog, velocity ramp, injected error), and `heartbeat_payload` / `encoder_payload`
build the cyclic frames. `sim_bus.robot.SimRobot` wires two of these to a plant and a bus.
It never imports `drivers`: the frame layout (`sim_bus.odrive.protocol`) comes from ODrive's
DBC for firmware 0.5.6.

Behaviour (simplifications of the firmware, chosen and documented here):
- Estop: axis_error |= ESTOP_REQUESTED, state IDLE. Clear_Errors: axis_error = 0 (state
  unchanged). Set_Axis_State: 1 IDLE, 8 CLOSED_LOOP_CONTROL; other requested states are
  ignored (counted). Set_Input_Vel's torque_ff is stored, unused. Set_Limits' vel_limit
  clamps the setpoint.
- The control mode defaults to VELOCITY_CONTROL (2) and the input mode to PASSTHROUGH (1), so
  a host that never sends Set_Controller_Mode still runs (the firmware's default is position
  control). Closed loop is refused (the axis stays IDLE) while the control mode is not
  VELOCITY or while axis_error is non-zero.
- Set_Input_Vel is ignored (counted) unless the axis is in CLOSED_LOOP_CONTROL with velocity
  control. Entering or leaving closed loop zeroes the input and the setpoint, so a stale
  command never drives the wheel after re-arming. VEL_RAMP moves the setpoint toward the
  input at vel_ramp_rate [rev/s²] (firmware default 1.0); PASSTHROUGH follows at once.
- Watchdog (watchdog_timeout_s > 0): every well-formed frame addressed to the axis feeds it
  (as in 0.5.x); when the axis is armed and no such frame arrives for the timeout, it sets
  WATCHDOG_TIMER_EXPIRED, goes IDLE and the wheel command drops to 0. It does not run while
  IDLE (so an axis waiting for a host does not latch an error). 0 disables it.
- Frames addressed to the axis with a wrong length or non-finite floats are ignored entirely
  (they do not feed the watchdog) and counted. Device → host ids seen with this node id (a
  duplicate node on the bus) and remote frames are counted and ignored.
- An injected error (`set_fault(True)`) latches MOTOR_FAILED and the heartbeat's motor-error
  flag and forces IDLE; the host clears it with Clear_Errors once the fault is gone.
- The trajectory-done flag of the heartbeat is always 1, as the firmware's initial value.
- Requests (remote frames) for Get_Iq (0x14) and Get_Bus_Voltage_Current (0x17) are answered
  (`sim_bus.odrive.measurements`, the 0.5.6 DBC; they feed the watchdog as any frame); other
  requests are counted as foreign. 0.5.6 has no Get_Temperature (its 0x15 is
  Get_Sensorless_Estimates, not answered).
- `reboot()` (a brown-out): IDLE, no error, every setting back to its power-up value, and
  pos_estimate counting from 0 again at the wheel's position then.

Mounting: motor rev = direction * gear_ratio * wheel rev (`sim_bus.mounting`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from sim_bus import mounting
from sim_bus.mounting import TWO_PI
from sim_bus.odrive.measurements import DEFAULT_ELECTRICAL, ElectricalModel, answered, measurement_payload
from sim_bus.odrive.protocol import (
    CMD_CLEAR_ERRORS,
    CMD_ESTOP,
    CMD_GET_ENCODER_ESTIMATES,
    CMD_HEARTBEAT,
    CMD_SET_AXIS_STATE,
    CMD_SET_CONTROLLER_MODE,
    CMD_SET_INPUT_VEL,
    CMD_SET_LIMITS,
    CONTROL_MODE_VELOCITY,
    DEVICE_TO_HOST_CMDS,
    INPUT_MODE_PASSTHROUGH,
    INPUT_MODE_VEL_RAMP,
    MAX_CONTROL_MODE,
    MAX_INPUT_MODE,
    ODRIVE_0_5_ERRORS,
    PAYLOAD_LENGTHS,
    STATE_CLOSED_LOOP_CONTROL,
    STATE_IDLE,
    STATE_NAMES,
    AxisErrorBits,
    arbitration_id,
    decode_f32_pair,
    decode_u32,
    decode_u32_pair,
    encode_encoder_estimates,
    encode_heartbeat,
)

_Handler = Callable[[bytes, float], bool]
"""(payload, t_s) -> True when the frame was applied (counted as a frame), False if refused."""


@dataclass(frozen=True, slots=True)
class AxisMount:
    """How one axis is wired to its wheel."""

    node_id: int
    gear_ratio: float = 1.0  # motor turns per wheel turn
    direction: int = 1  # +1/-1: motor rev = direction * gear_ratio * wheel rev

    def __post_init__(self) -> None:
        if not 0 <= self.node_id <= 63:
            raise ValueError(f"node_id must be 0..63, got {self.node_id}")
        mounting.check_gear_and_direction(self.gear_ratio, self.direction)


@dataclass(frozen=True, slots=True)
class AxisSettings:
    """Device configuration of one emulated axis (what odrivetool would have set)."""

    watchdog_timeout_s: float = 0.5  # 0 disables
    vel_ramp_rate_rev_s2: float = 1.0  # VEL_RAMP rate [motor rev/s²], firmware default
    vel_limit_rev_s: float = math.inf  # until Set_Limits: no clamp
    current_limit_a: float = 10.0
    error_bits: AxisErrorBits = ODRIVE_0_5_ERRORS
    electrical: ElectricalModel = DEFAULT_ELECTRICAL  # what the measurement requests report (bus voltage...)


def _clamp(value: float, limit: float) -> float:
    if -limit < value < limit:
        return value  # strictly inside: what max/min give, without the calls (NaN and the edges go below)
    return max(-limit, min(limit, value))


class AxisCommon:
    """What both emulated firmwares (0.5.6 here, 0.6 in axis06) do alike: the encoder frame, and
    the checks and effects of Set_Input_Vel's and Set_Limits' payloads. Subclasses set mount,
    counters, the limits and setpoints, axis_state, _pos_origin_rev, _direction and _gear_ratio; the
    robot sets `sample` (what the axis reads of its wheel) for the measurement answers."""

    mount: AxisMount
    settings: AxisSettings
    counters: dict[str, int]
    axis_state: int
    sample: Callable[[], tuple[float, float]] | None = None  # () -> (motor position [rev], wheel speed [rad/s])
    vel_limit_rev_s: float
    current_limit_a: float
    vel_setpoint_rev_s: float
    _pos_origin_rev: float
    _direction: int
    _gear_ratio: float

    def _finite_pair(self, data: bytes) -> tuple[float, float] | None:
        """The two f32 of a payload, or None (counted as non_finite) when one is not finite."""
        a, b = decode_f32_pair(data)
        if not (math.isfinite(a) and math.isfinite(b)):
            self.counters["non_finite"] += 1
            return None
        return a, b

    def _apply_limits(self, data: bytes) -> bool:
        """Set_Limits: vel_limit [rev/s], current_limit [A], both finite and >= 0; clamps the setpoint."""
        pair = self._finite_pair(data)
        if pair is None:
            return False
        vel_limit, current_limit = pair
        if vel_limit < 0.0 or current_limit < 0.0:
            self.counters["bad_value"] += 1
            return False
        self.vel_limit_rev_s, self.current_limit_a = vel_limit, current_limit
        self.vel_setpoint_rev_s = _clamp(self.vel_setpoint_rev_s, vel_limit)
        return True

    def encoder_estimates(self, wheel_motor_position_rev: float, wheel_speed_rad_s: float) -> tuple[float, float]:
        """(pos [motor rev], vel [motor rev/s]) from the plant's motor position (gear applied,
        direction not) and wheel speed [rad/s]."""
        pos = mounting.motor_position_rev(self.mount, wheel_motor_position_rev) - self._pos_origin_rev
        vel = mounting.motor_speed_rev_s(self.mount, wheel_speed_rad_s)
        return pos, vel

    def encoder_frame_payload(self, wheel_motor_position_rev: float, wheel_speed_rad_s: float) -> bytes:
        """encoder_payload(*encoder_estimates(...)) in one call (the frame of every encoder period):
        mounting's conversions spelt out, the same operations in the same order."""
        direction = self._direction
        return encode_encoder_estimates(direction * wheel_motor_position_rev - self._pos_origin_rev,
                                        direction * wheel_speed_rad_s * self._gear_ratio / TWO_PI)

    def measurement_reply(self, cmd: int) -> tuple[int, bytes]:
        """(arbitration id, payload) answering the measurement request `cmd` (Get_Iq, Get_Bus_Voltage_Current...)
        with the wheel's speed now (0 before the robot sets `sample`)."""
        speed_rev_s = 0.0 if self.sample is None else mounting.motor_speed_rev_s(self.mount, self.sample()[1])
        armed = self.axis_state == STATE_CLOSED_LOOP_CONTROL
        return arbitration_id(self.mount.node_id, cmd), measurement_payload(cmd, self.settings.electrical,
                                                                            speed_rev_s, armed)

    @staticmethod
    def encoder_payload(pos_rev: float, vel_rev_s: float) -> bytes:
        """Get_Encoder_Estimates (0x09): f32 pos [rev], f32 vel [rev/s]."""
        return encode_encoder_estimates(pos_rev, vel_rev_s)


class OdriveAxisSim(AxisCommon):
    """The protocol state of one emulated axis."""

    def __init__(self, name: str, mount: AxisMount, settings: AxisSettings | None = None) -> None:
        self.name = name
        self.mount = mount
        self.settings = settings if settings is not None else AxisSettings()
        self.bits = self.settings.error_bits
        self._node_id = mount.node_id
        self._direction, self._gear_ratio = mount.direction, mount.gear_ratio  # read per frame
        self._watchdog_timeout_s = self.settings.watchdog_timeout_s
        self.heartbeat_id = arbitration_id(mount.node_id, CMD_HEARTBEAT)
        self.encoder_id = arbitration_id(mount.node_id, CMD_GET_ENCODER_ESTIMATES)
        self.axis_state = STATE_IDLE
        self.axis_error = 0
        self.motor_error = False
        self.control_mode = CONTROL_MODE_VELOCITY
        self.input_mode = INPUT_MODE_PASSTHROUGH
        self.input_vel_rev_s = 0.0
        self.input_torque_ff_nm = 0.0
        self.vel_setpoint_rev_s = 0.0
        self.vel_limit_rev_s = self.settings.vel_limit_rev_s
        self.current_limit_a = self.settings.current_limit_a
        self.last_feed_s = 0.0
        self.t_s = 0.0
        self._fault_active = False
        self._pos_origin_rev = 0.0  # motor position [rev] where pos_estimate reads 0 (moved by a reboot)
        self._replies: list[tuple[int, bytes]] = []
        self.counters: dict[str, int] = {
            "requests": 0,  # measurement requests answered
            "frames": 0,  # well-formed frames addressed to this axis
            "bad_length": 0,
            "non_finite": 0,
            "bad_value": 0,
            "unsupported": 0,  # unknown command or requested state
            "foreign": 0,  # device → host ids or remote frames with our node id
            "vel_ignored": 0,  # Set_Input_Vel while not armed
            "closed_loop_refused": 0,
            "watchdog_trips": 0,
        }
        self._handlers: dict[int, _Handler] = {
            CMD_ESTOP: self._on_estop,
            CMD_CLEAR_ERRORS: self._on_clear_errors,
            CMD_SET_AXIS_STATE: self._on_set_axis_state,
            CMD_SET_CONTROLLER_MODE: self._on_set_controller_mode,
            CMD_SET_INPUT_VEL: self._on_set_input_vel,
            CMD_SET_LIMITS: self._on_set_limits,
        }

    # --- state ---------------------------------------------------------------------------
    @property
    def armed(self) -> bool:
        return self.axis_state == STATE_CLOSED_LOOP_CONTROL

    @property
    def state_name(self) -> str:
        return STATE_NAMES.get(self.axis_state, str(self.axis_state))

    @property
    def wheel_command_rad_s(self) -> float:
        """What the motor drives the wheel at now [wheel rad/s]; 0 unless armed."""
        if self.axis_state != STATE_CLOSED_LOOP_CONTROL:  # not armed (`armed`, spelt out: read every step)
            return 0.0
        # mounting.wheel_speed_rad_s spelt out, the same operations in the same order (read twice a step;
        # tests/sim/test_odrive_axis.py pins the equality).
        return self.vel_setpoint_rev_s * TWO_PI * self._direction / self._gear_ratio

    def _disarm(self) -> None:
        self.axis_state = STATE_IDLE
        self.input_vel_rev_s = 0.0
        self.vel_setpoint_rev_s = 0.0

    def _set_error(self, bits: int) -> None:
        self.axis_error |= bits
        self._disarm()

    @property
    def fault_active(self) -> bool:
        """An injected error is in force."""
        return self._fault_active

    def set_fault(self, active: bool) -> None:
        """Injected motor failure: while active, the error is (re)asserted and the axis IDLE."""
        self._fault_active = active
        if active:
            self.motor_error = True
            if not (self.axis_error & self.bits.motor_failed) or self.armed:
                self._set_error(self.bits.motor_failed)

    # --- time ----------------------------------------------------------------------------
    def next_event_s(self) -> float:
        """When the axis changes by itself next (the watchdog expiry) [s], inf if never."""
        timeout = self._watchdog_timeout_s
        if timeout > 0.0 and self.axis_state == STATE_CLOSED_LOOP_CONTROL:
            return self.last_feed_s + timeout
        return math.inf

    def update(self, t_s: float) -> None:
        """Advance the axis to t_s [s]: watchdog, velocity ramp."""
        dt = t_s - self.t_s
        if dt < 0.0:
            return
        self.t_s = t_s
        if self.axis_state != STATE_CLOSED_LOOP_CONTROL:
            return  # not armed: no watchdog, no ramp
        timeout = self._watchdog_timeout_s
        if timeout > 0.0 and t_s >= self.last_feed_s + timeout - 1e-12:
            self.counters["watchdog_trips"] += 1
            self._set_error(self.bits.watchdog_timer_expired)
            return  # now IDLE
        target = _clamp(self.input_vel_rev_s, self.vel_limit_rev_s)
        if self.input_mode == INPUT_MODE_VEL_RAMP:
            step = self.settings.vel_ramp_rate_rev_s2 * dt
            delta = target - self.vel_setpoint_rev_s
            self.vel_setpoint_rev_s += _clamp(delta, step)
        else:
            self.vel_setpoint_rev_s = target

    # --- frames in -----------------------------------------------------------------------
    def addressed(self, arbitration_id: int, is_extended_id: bool = False) -> bool:
        return not is_extended_id and (arbitration_id >> 5) == self.mount.node_id

    def handle_frame(
        self,
        arbitration_id: int,
        data: bytes,
        t_s: float,
        *,
        is_extended_id: bool = False,
        is_remote_frame: bool = False,
    ) -> bool:
        """Apply one received frame at time t_s [s]; False if it is not addressed to this axis."""
        if is_extended_id or (arbitration_id >> 5) != self._node_id:  # `addressed`, spelt out: every frame
            return False
        cmd = arbitration_id & 0x1F
        if is_remote_frame or cmd in DEVICE_TO_HOST_CMDS:
            if is_remote_frame and answered(cmd, is_06=False):
                self.counters["requests"] += 1
                self._replies.append(self.measurement_reply(cmd))
                self.last_feed_s = t_s
                return True
            self.counters["foreign"] += 1
            if is_remote_frame:
                self.last_feed_s = t_s  # a request to the axis feeds the watchdog, like any frame
            return True
        lengths = PAYLOAD_LENGTHS.get(cmd)
        if lengths is not None and len(data) not in lengths:
            self.counters["bad_length"] += 1  # a malformed frame does not feed the watchdog
            return True
        handler = self._handlers.get(cmd)
        if handler is None:
            self._feed(t_s)
            self.counters["unsupported"] += 1
        elif handler(data, t_s):
            self.counters["frames"] += 1
        return True

    def _feed(self, t_s: float) -> None:
        self.last_feed_s = t_s

    def _on_estop(self, data: bytes, t_s: float) -> bool:
        self._feed(t_s)
        self._set_error(self.bits.estop_requested)
        return True

    def _on_clear_errors(self, data: bytes, t_s: float) -> bool:
        self._feed(t_s)
        self.axis_error = 0
        self.motor_error = False
        if self._fault_active:
            self.set_fault(True)  # the injected error is still there: it latches again
        return True

    def _on_set_axis_state(self, data: bytes, t_s: float) -> bool:
        self._feed(t_s)
        self._request_state(decode_u32(data))
        return True

    def _on_set_controller_mode(self, data: bytes, t_s: float) -> bool:
        control_mode, input_mode = decode_u32_pair(data)
        if control_mode > MAX_CONTROL_MODE or input_mode > MAX_INPUT_MODE:
            self.counters["bad_value"] += 1
            return False
        self._feed(t_s)
        self.control_mode = control_mode
        self.input_mode = input_mode
        if control_mode != CONTROL_MODE_VELOCITY:
            self.input_vel_rev_s = 0.0
            self.vel_setpoint_rev_s = 0.0
        return True

    def _on_set_input_vel(self, data: bytes, t_s: float) -> bool:
        pair = self._finite_pair(data)
        if pair is None:
            return False
        vel, torque_ff = pair
        self.last_feed_s = t_s  # _feed
        if self.axis_state == STATE_CLOSED_LOOP_CONTROL and self.control_mode == CONTROL_MODE_VELOCITY:
            self.input_vel_rev_s = vel
            self.input_torque_ff_nm = torque_ff
            if self.input_mode != INPUT_MODE_VEL_RAMP:
                self.vel_setpoint_rev_s = _clamp(vel, self.vel_limit_rev_s)
        else:
            self.counters["vel_ignored"] += 1
        return True

    def _on_set_limits(self, data: bytes, t_s: float) -> bool:
        if not self._apply_limits(data):
            return False
        self._feed(t_s)  # 0.5.6 counts Set_Limits as a watchdog feed (0.6 does not)
        return True

    def _request_state(self, requested: int) -> None:
        if requested == STATE_IDLE:
            self._disarm()
        elif requested == STATE_CLOSED_LOOP_CONTROL:
            if self.armed:
                return
            if self.axis_error != 0 or self.control_mode != CONTROL_MODE_VELOCITY:
                self.counters["closed_loop_refused"] += 1
                return
            self._disarm()  # zero input and setpoint, then arm
            self.axis_state = STATE_CLOSED_LOOP_CONTROL
        else:
            self.counters["unsupported"] += 1

    # --- frames out ----------------------------------------------------------------------
    def take_replies(self) -> list[tuple[int, bytes]]:
        """The answers to requests due since the last call, as (arbitration id, payload); SimRobot sends them."""
        replies, self._replies = self._replies, []
        return replies

    def heartbeat_payload(self) -> bytes:
        """Heartbeat (0x01), 8 bytes as the 0.5.6 DBC lays them out."""
        return encode_heartbeat(self.axis_error, self.axis_state, self.motor_error)

    def reboot(self, wheel_motor_position_rev: float, wheel_speed_rad_s: float = 0.0) -> None:
        """Restart as after a power cycle: IDLE, no error, power-up settings, pos_estimate 0 here.

        wheel_motor_position_rev: the plant's motor position now (gear applied, direction not).
        """
        self.axis_state = STATE_IDLE
        self.axis_error = 0
        self.motor_error = False
        self.control_mode = CONTROL_MODE_VELOCITY
        self.input_mode = INPUT_MODE_PASSTHROUGH
        self.input_vel_rev_s = self.input_torque_ff_nm = self.vel_setpoint_rev_s = 0.0
        self.vel_limit_rev_s = self.settings.vel_limit_rev_s
        self.current_limit_a = self.settings.current_limit_a
        self.counters["reboots"] = self.counters.get("reboots", 0) + 1
        if self._fault_active:
            self.set_fault(True)  # the injected error is still there after the restart
        self._pos_origin_rev = mounting.motor_position_rev(self.mount, wheel_motor_position_rev)
