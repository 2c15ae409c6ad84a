"""One ODrive axis driving one wheel over CANSimple, as a `drivers.base.WheelDrive`.

Units: the drive speaks motor turns (rev, rev/s); `OdriveAxis` converts to wheel rad and rad/s
through the gear ratio (motor turns per wheel turn) and the mounting direction (+1 or -1).
"""

from __future__ import annotations

from collections.abc import Callable

import can

from drivers.base import DriveStatus, WheelFeedback
from drivers.can_port import BadFrame, CanPort
from drivers.common import STATUS_BEFORE_CONTACT, EnableLatch, WheelScaling
from drivers.odrive.frames import (
    CMD_GET_ENCODER_ESTIMATES,
    CMD_HEARTBEAT,
    MAX_NODE_ID,
    AxisState,
    ControlMode,
    InputMode,
    arbitration_id,
    axis_state_name,
    decode_encoder_estimates,
    decode_heartbeat,
    describe_axis_error,
    encode_clear_errors,
    encode_estop,
    encode_set_axis_state,
    encode_set_controller_mode,
    encode_set_input_vel,
    encode_set_limits,
)

__all__ = ["OdriveAxis"]

_RESTART_WINDOW_REV = 1.0  # a rebooted axis reports pos_estimate within this of 0 [motor rev] ...
_RESTART_MARGIN_REV = 0.25  # ... after a step this much beyond what its velocity explains


class OdriveAxis:
    """One ODrive axis driving one wheel over CANSimple; implements `drivers.base.WheelDrive`.

    Every method returns at once: commands are sent immediately through the port (no queue),
    and feedback is taken in by the port's `poll`, which calls this axis' frame handlers.

    Wheel angle precision: the drive sends pos_estimate as float32. The first position received
    is kept as the origin and the angle is the float64 difference of the decoded float32 values,
    which is exact, so no precision is lost here; what is left is the drive's own float32
    resolution, one unit in the last place of |pos|: 2**(floor(log2|pos|) - 23) rev, e.g.
    2**-7 = 0.0078 rev (0.049 rad) per step for |pos| in [65536, 131072) rev (1e5 rev), and
    1.2e-7 rev near 1 rev.

    Reboot: a heartbeat that shows the axis out of closed loop with no error bits while it was
    armed (or another node set it IDLE), or a pos_estimate back near 0 by a step its velocity
    cannot explain, is a reboot: `status().rebooted` says which until the next `request_enable`,
    and the angle goes on from where it was instead of jumping with the restarted pos_estimate.
    """

    def __init__(
        self,
        name: str,
        port: CanPort,
        node_id: int,
        gear_ratio: float = 1.0,
        direction: int = 1,
        clock: Callable[[], float] | None = None,
    ) -> None:
        """Register this axis' Heartbeat and Get_Encoder_Estimates ids on `port`.

        name: the wheel, "right" or "left".
        node_id: the axis' CANSimple node id (0..63).
        gear_ratio: motor turns per wheel turn (> 0).
        direction: +1 if a positive motor turn drives the wheel forward, -1 if mirrored.
        clock: if given, stamps outgoing frames [s] for the port's frame log; otherwise the
            port stamps them with its log clock.
        """
        if not 0 <= node_id <= MAX_NODE_ID:
            raise ValueError(f"{name}: ODrive node id must be 0..{MAX_NODE_ID}, got {node_id}")
        # motor rev <-> wheel rad, direction included
        self._scaling = WheelScaling(name, gear_ratio, direction)
        self.name = name
        self.node_id = node_id
        self.gear_ratio = self._scaling.gear_ratio
        self.direction = direction
        self._port = port
        self._clock = clock

        self._origin_rev: float | None = None
        self._feedback: WheelFeedback | None = None
        self._status = STATUS_BEFORE_CONTACT
        self._axis_state: int | None = None
        self._axis_error = 0
        self._error_text = ""
        self._enable = EnableLatch()
        self._rebooted = ""
        self._rebase = False  # the next encoder frame continues the angle from the last one
        self._last_rel_rev = 0.0  # pos - origin of the last encoder frame [motor rev]
        self._last_vel_rev_s = 0.0

        self.bad_frames = 0
        self.heartbeats = 0
        self.encoder_frames = 0
        self.send_failures = 0

        self.heartbeat_id = arbitration_id(node_id, CMD_HEARTBEAT)
        self.encoder_id = arbitration_id(node_id, CMD_GET_ENCODER_ESTIMATES)
        port.register(self.heartbeat_id, self._on_heartbeat)
        port.register(self.encoder_id, self._on_encoder_estimates)

    # --- WheelDrive ------------------------------------------------------------------------
    def request_enable(self, now_s: float) -> None:
        """Send velocity mode + passthrough, Clear_Errors, zero speed, CLOSED_LOOP_CONTROL.

        The zero speed before closed loop keeps a speed commanded before a fault from coming
        back when the axis re-arms. `status().armed` becomes true only once a heartbeat taken
        in after this call reports CLOSED_LOOP_CONTROL and no error.
        """
        self._enable.request()
        self._rebooted = ""
        self._refresh_status()
        node = self.node_id
        self._send(encode_set_controller_mode(node, ControlMode.VELOCITY_CONTROL, InputMode.PASSTHROUGH))
        self._send(encode_clear_errors(node))
        self._send(encode_set_input_vel(node, 0.0))
        self._send(encode_set_axis_state(node, AxisState.CLOSED_LOOP_CONTROL))

    def set_wheel_speed(self, wheel_speed_rad_s: float, now_s: float) -> None:
        """Command the wheel speed [rad/s] as Set_Input_Vel [motor rev/s] = w * gear * dir / 2π.

        Raises ValueError for a non-finite speed (the caller must never pass one).
        """
        self._send(encode_set_input_vel(self.node_id, self._scaling.to_motor(wheel_speed_rad_s)))

    def feedback(self) -> WheelFeedback | None:
        """Latest wheel angle [rad] (from the first reading), speed [rad/s] and receive time [s]."""
        return self._feedback

    def status(self) -> DriveStatus:
        """Latest heartbeat: armed, state name, axis error bits and names, heartbeat time [s]."""
        return self._status

    def disable(self, now_s: float) -> None:
        """Send Set_Input_Vel 0, then Set_Axis_State IDLE (motor released)."""
        self._drop_enable()
        self._send(encode_set_input_vel(self.node_id, 0.0))
        self._send(encode_set_axis_state(self.node_id, AxisState.IDLE))

    def forget_commands(self) -> None:
        """Nothing to drop: every command is sent the moment it is given, none waits in a queue here.

        (Frames already handed to the OS or adapter transmit queue cannot be recalled via
        python-can; after a fault the caller re-arms with `request_enable`, which zeroes the speed.)
        """

    # --- ODrive extras -----------------------------------------------------------------------
    def estop(self, now_s: float) -> None:
        """Send Estop: the drive goes IDLE and latches ESTOP_REQUESTED until Clear_Errors."""
        self._drop_enable()
        self._send(encode_estop(self.node_id))

    def clear_errors(self, now_s: float) -> None:
        """Send Clear_Errors."""
        self._send(encode_clear_errors(self.node_id))

    def set_limits(self, vel_limit_rev_s: float, current_limit_a: float, now_s: float) -> None:
        """Send Set_Limits: motor velocity limit [motor rev/s] and current limit [A]."""
        self._send(encode_set_limits(self.node_id, vel_limit_rev_s, current_limit_a))

    def counters(self) -> dict[str, int]:
        """Frames of this axis taken in or refused, since construction."""
        return {
            "bad_frames": self.bad_frames,
            "heartbeats": self.heartbeats,
            "encoder_frames": self.encoder_frames,
            "send_failures": self.send_failures,
        }

    # --- frame handlers (called by the port's poll) -------------------------------------------
    def _on_heartbeat(self, msg: can.Message, now_s: float) -> None:
        try:
            axis_error, axis_state = decode_heartbeat(msg.data)
        except BadFrame:
            self.bad_frames += 1
            raise
        self.heartbeats += 1
        if axis_error != self._axis_error:
            self._error_text = describe_axis_error(axis_error)
        self._axis_error = axis_error
        self._axis_state = axis_state
        # Falling out of closed loop (watchdog, fault, e-stop) drops the enable: re-arm deliberately only.
        dropped = self._enable.update(axis_state == AxisState.CLOSED_LOOP_CONTROL and axis_error == 0)
        if dropped and axis_error == 0:
            self._rebooted = f"heartbeat {axis_state_name(axis_state)} with no error while armed"
            self._rebase = self._origin_rev is not None
        self._refresh_status(now_s)

    def _on_encoder_estimates(self, msg: can.Message, now_s: float) -> None:
        try:
            pos_rev, vel_rev_s = decode_encoder_estimates(msg.data)
        except BadFrame:
            self.bad_frames += 1
            raise
        self.encoder_frames += 1
        origin_rev = self._origin_rev
        if origin_rev is None:
            origin_rev = self._origin_rev = pos_rev
        elif self._rebase or self._restarted(pos_rev - origin_rev, pos_rev, vel_rev_s, now_s):
            self._rebase = False  # pos_estimate restarted: the angle goes on from the last one
            origin_rev = self._origin_rev = pos_rev - self._last_rel_rev
        # Both are exact float32 values held in float64: their difference is exact (until a re-base).
        self._last_rel_rev, self._last_vel_rev_s = pos_rev - origin_rev, vel_rev_s
        self._feedback = WheelFeedback(
            angle_rad=self._scaling.to_wheel(self._last_rel_rev),
            speed_rad_s=self._scaling.to_wheel(vel_rev_s),
            stamp_s=now_s,
        )

    def _restarted(self, rel_rev: float, pos_rev: float, vel_rev_s: float, now_s: float) -> bool:
        """pos_estimate back near 0 by a step the velocity cannot explain: the axis rebooted."""
        last = self._feedback
        if last is None or abs(pos_rev) > _RESTART_WINDOW_REV:
            return False
        speed_rev_s = max(abs(vel_rev_s), abs(self._last_vel_rev_s))
        if abs(rel_rev - self._last_rel_rev) <= 2.0 * speed_rev_s * (now_s - last.stamp_s) + _RESTART_MARGIN_REV:
            return False
        self._rebooted = "pos_estimate restarted at 0"
        self._drop_enable()
        return True

    # --- internals ---------------------------------------------------------------------------
    def _send(self, msg: can.Message) -> None:
        if self._clock is not None:
            msg.timestamp = self._clock()
        if not self._port.send(msg):
            self.send_failures += 1

    def _drop_enable(self) -> None:
        self._enable.drop()
        self._refresh_status()

    def _refresh_status(self, alive_stamp_s: float | None = None) -> None:
        """Rebuild the cached status (only when something changed, to keep `status()` free)."""
        if self._axis_state is None:
            return  # no heartbeat yet: stays UNKNOWN
        stamp = alive_stamp_s if alive_stamp_s is not None else self._status.alive_stamp_s
        self._status = DriveStatus(
            armed=self._enable.armed,
            state=axis_state_name(self._axis_state),
            error_code=self._axis_error,
            error_text=self._error_text,
            alive_stamp_s=stamp,
            rebooted=self._rebooted,
        )
