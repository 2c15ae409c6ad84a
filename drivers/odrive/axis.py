"""One ODrive axis driving one wheel over CANSimple (firmware 0.5.x or 0.6.x), as a `drivers.base.WheelDrive`.

Units: the drive speaks motor turns (rev, rev/s); `OdriveAxis` converts to wheel rad and rad/s
through the gear ratio (motor turns per wheel turn) and the mounting direction (+1 or -1).

Firmware: "0.5" or "0.6" set by hand, or "auto": `detect.FirmwareDetector` decides from the
heartbeat layout and a Get_Version probe when the axis is asked to arm. Until the firmware is
known, the axis is sent Get_Version requests only (and zero speed and IDLE if it is disabled
meanwhile): the arming sequence, which configures it, waits for the decision (docs/drives.md §6).
A guard refuses anything outside `frames.SAME_MEANING_CMDS` before then; heartbeats are read for
liveness and state only, and the axis does not arm. `bring_up.BringUp` holds that state and the 0.6 watchdog
set-up; this module holds the `WheelDrive` surface and the frame handlers.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path

import can

from drivers.base import DriveStatus, WheelFeedback
from drivers.can_port import BadFrame, CanPort
from drivers.common import STATUS_BEFORE_CONTACT, EnableLatch, WheelScaling
from drivers.odrive.bring_up import BringUp, FirmwareSetting, VersionRequest
from drivers.odrive.codec06 import CMD_GET_ERROR, CMD_TX_SDO, decode_get_error, decode_tx_sdo, decode_version
from drivers.odrive.endpoints import FlatEndpoints
from drivers.odrive.frames import (
    CMD_GET_BUS_VOLTAGE_CURRENT,
    CMD_GET_ENCODER_ESTIMATES,
    CMD_GET_VERSION,
    CMD_HEARTBEAT,
    CMD_SET_INPUT_VEL,
    MAX_NODE_ID,
    SAME_MEANING_CMDS,
    AxisState,
    ControlMode,
    InputMode,
    arbitration_id,
    axis_state_name,
    decode_bus_voltage_v,
    decode_encoder_estimates,
    decode_heartbeat,
    encode_estop,
    encode_set_axis_state,
    encode_set_controller_mode,
    encode_set_input_vel,
    encode_set_input_vel_on,
    encode_set_limits,
    split_arbitration_id,
)
from drivers.odrive.messages import request_frame

__all__ = ["OdriveAxis"]

_LOG = logging.getLogger(__name__)
_COUNTERS = ("bad_frames", "heartbeats", "encoder_frames", "send_failures", "version_replies", "error_replies",
             "tx_sdo_frames", "ignored_frames", "refused_before_detection", "bus_voltage_replies")
_RESTART_WINDOW_REV = 1.0  # a rebooted axis reports pos_estimate within this of 0 [motor rev] ...
_RESTART_MARGIN_REV = 0.25  # ... after a step this much beyond what its velocity explains


class OdriveAxis:
    """One ODrive axis driving one wheel over CANSimple; implements `drivers.base.WheelDrive`.

    Every method returns at once: commands are sent immediately through the port (no queue),
    feedback is taken in by the port's `poll`, which calls this axis' frame handlers, and the
    bring-up (detection, watchdog set-up) advances in those handlers and at each end of cycle.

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
        *,
        firmware: FirmwareSetting = "0.5",
        version_request: VersionRequest = "rtr",
        wheel_speed_limit_rad_s: float | None = None,
        current_limit_a: float = 10.0,
        watchdog_timeout_s: float | None = None,
        flat_endpoints: FlatEndpoints | str | Path | None = None,
        heartbeat_period_s: float = 0.1,
    ) -> None:
        """Register this axis' ids on `port`.

        name: the wheel, "right" or "left". node_id: the axis' CANSimple node id (0..63).
        gear_ratio: motor turns per wheel turn (> 0).
        direction: +1 if a positive motor turn drives the wheel forward, -1 if mirrored.
        clock: if given, stamps outgoing frames [s] for the port's frame log; otherwise the
            port stamps them with its log clock.
        firmware: "0.5", "0.6" or "auto" (detect while arming).
        version_request: how Get_Version and Get_Error are requested, "rtr" or "empty" (a data
            frame without payload, for adapters that cannot send RTR).
        wheel_speed_limit_rad_s: if given, Set_Limits tells the drive this wheel speed limit
            (as motor rev/s) with current_limit_a [A] at every arming.
        watchdog_timeout_s, flat_endpoints: 0.6 only: enable the drive's CAN watchdog with this
            timeout [s] at arming, through the endpoint ids of this flat_endpoints.json.
        heartbeat_period_s: the drive's heartbeat period [s] (heartbeat_msg_rate_ms / 1000).
        Raises ValueError for a bad argument or an unusable flat_endpoints.json.
        """
        if not 0 <= node_id <= MAX_NODE_ID:
            raise ValueError(f"{name}: ODrive node id must be 0..{MAX_NODE_ID}, got {node_id}")
        # motor rev <-> wheel rad, direction included
        self._scaling = WheelScaling(name, gear_ratio, direction)
        self._rad_per_rev = self._scaling.rad_per_unit  # the per-frame factors (to_wheel, to_motor)
        self._units_per_rad = self._scaling.units_per_rad
        self.name = name
        self.node_id = node_id
        self.gear_ratio = self._scaling.gear_ratio
        self.direction = direction
        self._port = port
        self._clock = clock
        self._limits: tuple[float, float] | None = None
        if wheel_speed_limit_rad_s is not None:
            self._limits = (abs(self._scaling.to_motor(wheel_speed_limit_rad_s)), current_limit_a)
            encode_set_limits(node_id, *self._limits)  # ValueError now, not at arming
        self._bring_up = BringUp(name, node_id, port, firmware=firmware, version_request=version_request,
                                 watchdog_timeout_s=watchdog_timeout_s, flat_endpoints=flat_endpoints,
                                 heartbeat_period_s=heartbeat_period_s)

        self._origin_rev: float | None = None
        self._feedback: WheelFeedback | None = None
        self._status = STATUS_BEFORE_CONTACT
        self._axis_state: int | None = None
        self._axis_error = 0
        self._last_heartbeat: tuple[bytes, float] | None = None
        self._enable = EnableLatch()
        self._counters = dict.fromkeys(_COUNTERS, 0)
        self._rebooted = ""  # why the axis is known to have restarted since the last request_enable
        self._rebase = False  # the next encoder frame continues the angle from the last one
        self._arming_deferred = False  # an arming request waits for the firmware detection
        self._last_rel_rev = 0.0  # pos - origin of the last encoder frame [motor rev]
        self._last_vel_rev_s = 0.0

        self.heartbeat_id = arbitration_id(node_id, CMD_HEARTBEAT)
        self.encoder_id = arbitration_id(node_id, CMD_GET_ENCODER_ESTIMATES)
        self._input_vel_id = arbitration_id(node_id, CMD_SET_INPUT_VEL)
        port.register(self.heartbeat_id, self._on_heartbeat)
        port.register(self.encoder_id, self._on_encoder_estimates)
        port.register(arbitration_id(node_id, CMD_GET_BUS_VOLTAGE_CURRENT), self._on_bus_voltage)
        self.bus_voltage_v: float | None = None  # the last Get_Bus_Voltage_Current reply [V] (request_bus_voltage)
        if firmware != "0.5":
            port.register(arbitration_id(node_id, CMD_GET_VERSION), self._on_version)
            port.register(arbitration_id(node_id, CMD_GET_ERROR), self._on_get_error)
            port.register(arbitration_id(node_id, CMD_TX_SDO), self._on_tx_sdo)
            port.add_cycle_hook(self._on_end_cycle)

    # --- counters (attribute access kept for callers of the 0.5-only axis) ----------------
    @property
    def bad_frames(self) -> int:
        return self._counters["bad_frames"]

    @property
    def heartbeats(self) -> int:
        return self._counters["heartbeats"]

    @property
    def encoder_frames(self) -> int:
        return self._counters["encoder_frames"]

    @property
    def send_failures(self) -> int:
        return self._counters["send_failures"]

    @property
    def firmware(self) -> str | None:
        """"0.5" or "0.6" once known, None while detecting (or after a failed detection)."""
        codec = self._bring_up.codec
        return None if codec is None else codec.firmware

    # --- WheelDrive ------------------------------------------------------------------------
    def request_enable(self, now_s: float) -> None:
        """Send velocity mode + passthrough, Clear_Errors, zero speed, Set_Limits, CLOSED_LOOP_CONTROL.

        The zero speed before closed loop keeps a speed commanded before a fault from coming
        back when the axis re-arms. Set_Limits (when a wheel speed limit was given) makes the
        drive refuse more than the daemon's limit. With firmware "auto" the detection starts
        here and the frames above wait until it has decided: before that the axis is sent
        Get_Version requests only (and zero speed and IDLE if it is disabled meanwhile).
        `status().armed` becomes true only once the firmware is known, any 0.6 watchdog set-up
        is verified, and a heartbeat taken in after Set_Axis_State (0.6: more than one heartbeat
        period after it, as a 0.6 heartbeat carries no sequence number) reports
        CLOSED_LOOP_CONTROL and no error.
        """
        self._enable.request()
        self._last_heartbeat = None  # only heartbeats taken in from now on may arm
        self._rebooted = ""
        self._bring_up.start(now_s)
        if self._bring_up.codec is not None:
            self._send_arming(now_s)  # firmware set by hand, or detected at an earlier attempt
        else:
            # Detection first: nothing configures or arms the axis before it. Zero speed (Set_Input_Vel
            # means the same on 0.5 and 0.6) stops an axis an earlier run left turning in closed loop.
            self._arming_deferred = True
            self._send(encode_set_input_vel(self.node_id, 0.0))
        self._advance(now_s)
        self._refresh_status()

    def _send_arming(self, now_s: float) -> None:
        """The arming sequence (see request_enable), once the firmware is known."""
        self._arming_deferred = False
        self._last_heartbeat = None  # only heartbeats taken in after Set_Axis_State may arm
        node = self.node_id
        self._send(encode_set_controller_mode(node, ControlMode.VELOCITY_CONTROL, InputMode.PASSTHROUGH))
        self._send(self._bring_up.clear_errors_frame())
        self._send(encode_set_input_vel(node, 0.0))
        if self._limits is not None:
            self._send(encode_set_limits(node, *self._limits))
        self._send(encode_set_axis_state(node, AxisState.CLOSED_LOOP_CONTROL))
        self._bring_up.arming_sent(now_s)

    def set_wheel_speed(self, wheel_speed_rad_s: float, now_s: float) -> None:
        """Command the wheel speed [rad/s] as Set_Input_Vel [motor rev/s] = w * gear * dir / 2π.

        Raises ValueError for a non-finite speed (the caller must never pass one). Nothing is
        sent while the arming waits for the firmware detection (the axis is not in closed loop).
        """
        if self._arming_deferred:
            return
        self._send(encode_set_input_vel_on(self._input_vel_id, wheel_speed_rad_s * self._units_per_rad))

    def feedback(self) -> WheelFeedback | None:
        """Latest wheel angle [rad] (from the first reading), speed [rad/s] and receive time [s]."""
        return self._feedback

    def status(self) -> DriveStatus:
        """Latest heartbeat: armed, state name, error bits and names, heartbeat time [s], firmware info."""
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
    def request_bus_voltage(self, now_s: float) -> None:
        """Ask Get_Bus_Voltage_Current (a request: it sets nothing, the same on 0.5 and 0.6); the reply
        lands in `bus_voltage_v` [V]. Sent only when asked (by `commission` at bring-up), never by `run`."""
        self._send(request_frame(self.node_id, CMD_GET_BUS_VOLTAGE_CURRENT, remote=self._bring_up.remote_requests))

    def estop(self, now_s: float) -> None:
        """Send Estop: the drive goes IDLE and latches ESTOP_REQUESTED until Clear_Errors."""
        self._drop_enable()
        self._send(encode_estop(self.node_id))

    def clear_errors(self, now_s: float) -> None:
        """Send Clear_Errors (the detected firmware's form; the one-byte form while detecting)."""
        self._send(self._bring_up.clear_errors_frame())

    def set_limits(self, vel_limit_rev_s: float, current_limit_a: float, now_s: float) -> None:
        """Send Set_Limits: motor velocity limit [motor rev/s] and current limit [A]."""
        self._send(encode_set_limits(self.node_id, vel_limit_rev_s, current_limit_a))

    def counters(self) -> dict[str, int]:
        """Frames of this axis taken in, refused or not sent, since construction."""
        return dict(self._counters)

    # --- frame handlers (called by the port's poll) -------------------------------------------
    def _on_heartbeat(self, msg: can.Message, now_s: float) -> None:
        data = bytes(msg.data)
        try:
            axis_error, axis_state = decode_heartbeat(data)
        except BadFrame:
            self._counters["bad_frames"] += 1
            raise
        self._counters["heartbeats"] += 1
        self._axis_error, self._axis_state = axis_error, axis_state
        self._last_heartbeat = (data, now_s)
        self._bring_up.on_heartbeat(data, now_s)
        # Detection first (a probe may have timed out by now), so this heartbeat is read with the codec.
        self._advance(now_s, reread=False)
        self._apply_heartbeat()

    def _on_encoder_estimates(self, msg: can.Message, now_s: float) -> None:
        try:
            pos_rev, vel_rev_s = decode_encoder_estimates(msg.data)
        except BadFrame:
            self._counters["bad_frames"] += 1
            raise
        self._counters["encoder_frames"] += 1
        origin_rev = self._origin_rev
        if origin_rev is None:
            origin_rev = self._origin_rev = pos_rev
        elif self._rebase or (abs(pos_rev) <= _RESTART_WINDOW_REV  # (_restarted's first test, kept out of a call)
                              and self._restarted(pos_rev - origin_rev, pos_rev, vel_rev_s, now_s)):
            self._rebase = False  # pos_estimate restarted: the angle goes on from the last one
            origin_rev = self._origin_rev = pos_rev - self._last_rel_rev
        # Both are exact float32 values held in float64: their difference is exact (until a re-base).
        self._last_rel_rev, self._last_vel_rev_s = pos_rev - origin_rev, vel_rev_s
        rad_per_rev = self._rad_per_rev  # WheelScaling.to_wheel, inlined: this runs for every frame
        # (angle_rad, speed_rad_s, stamp_s) by position: keyword parsing cost a third of the frame's decode.
        self._feedback = WheelFeedback(self._last_rel_rev * rad_per_rev, vel_rev_s * rad_per_rev, now_s)

    def _on_version(self, msg: can.Message, now_s: float) -> None:
        if len(msg.data) != 8:
            # Another host's request (0 bytes), or on node 0's id 0x000 a CANopen NMT command.
            self._counters["ignored_frames"] += 1
            if self._bring_up.watch is not None:
                self._bring_up.watch.on_frame(msg, now_s)
            return
        version = decode_version(msg.data)  # also after a 0.5 decision: a late answer is a disagreement
        self._counters["version_replies"] += 1
        self._bring_up.on_version(version, now_s)
        self._advance(now_s)

    def _on_bus_voltage(self, msg: can.Message, now_s: float) -> None:
        if len(msg.data) != 8:  # a request (another host's, or ours echoed): not a reply
            self._counters["ignored_frames"] += 1
            return
        volts = decode_bus_voltage_v(msg.data)
        if volts is None:
            self._counters["bad_frames"] += 1
            return
        self._counters["bus_voltage_replies"] += 1
        self.bus_voltage_v = volts

    def _on_get_error(self, msg: can.Message, now_s: float) -> None:
        if self.firmware != "0.6":
            self._counters["ignored_frames"] += 1  # 0.5: Get_Motor_Error, not decoded here
            return
        try:
            active, disarm_reason = decode_get_error(msg.data)
        except BadFrame:
            self._counters["bad_frames"] += 1
            raise
        self._counters["error_replies"] += 1
        self._bring_up.on_get_error(active, disarm_reason)
        self._refresh_status()

    def _on_tx_sdo(self, msg: can.Message, now_s: float) -> None:
        if self.firmware != "0.6":
            self._counters["ignored_frames"] += 1  # 0.5: Get_Sensorless_Error
            return
        try:
            endpoint_id, value = decode_tx_sdo(msg.data)
        except BadFrame:
            self._counters["bad_frames"] += 1
            raise
        self._counters["tx_sdo_frames"] += 1
        self._bring_up.on_tx_sdo(endpoint_id, value, now_s)
        self._advance(now_s)

    def _on_end_cycle(self, now_s: float) -> None:
        """One bring-up step per control cycle: probe and SDO timeouts, reads due."""
        if not self._bring_up.settled:
            self._advance(now_s)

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
    def _advance(self, now_s: float, *, reread: bool = True) -> None:
        """Step the bring-up; send what it asks for; re-read the latest heartbeat when it changed."""
        changed, frames = self._bring_up.step(now_s)
        for frame in frames:
            self._send(frame)
        if not changed:
            return
        if self._arming_deferred and self._bring_up.codec is not None and self._bring_up.failure is None:
            self._send_arming(now_s)  # detection decided just now (after any 0.6 watchdog set-up it started)
        if self._bring_up.failure is not None:
            self._arming_deferred = False
            # Nothing version-dependent was sent; leave the axis released, not half-armed.
            self._drop_enable()
            self._send(encode_set_input_vel(self.node_id, 0.0))
            self._send(encode_set_axis_state(self.node_id, AxisState.IDLE))
        if reread:
            self._apply_heartbeat()

    def _apply_heartbeat(self) -> None:
        """(Re)read the latest heartbeat taken in since the arming request, with the codec if known."""
        last = self._last_heartbeat
        if last is not None:
            data, recv_s = last
            ok, may_arm = self._bring_up.judge_heartbeat(data, recv_s)
            # Falling out of closed loop (watchdog, fault, e-stop) drops the enable: re-arm deliberately only.
            dropped = self._enable.update(ok, may_arm=may_arm)
            if dropped and self._axis_error == 0 and self._axis_state != AxisState.CLOSED_LOOP_CONTROL:
                # Out of closed loop with no error while armed: the axis restarted (power, brown-out).
                self._rebooted = f"heartbeat {axis_state_name(self._axis_state or 0)} with no error while armed"
                self._rebase = self._origin_rev is not None
            self._refresh_status(recv_s)
        else:
            self._refresh_status()

    def _send(self, msg: can.Message) -> None:
        if self._bring_up.codec is None and split_arbitration_id(msg.arbitration_id)[1] not in SAME_MEANING_CMDS:
            # Defence in depth: nothing whose meaning differs between 0.5 and 0.6 goes out before detection.
            self._counters["refused_before_detection"] += 1
            _LOG.error("%s: refused to send 0x%03X before the firmware is known", self.name, msg.arbitration_id)
            return
        if self._clock is not None:
            msg.timestamp = self._clock()
        if not self._port.send(msg):
            self._counters["send_failures"] += 1

    def _drop_enable(self) -> None:
        self._arming_deferred = False
        self._enable.drop()
        self._refresh_status()

    def _refresh_status(self, alive_stamp_s: float | None = None) -> None:
        """Rebuild the cached status (only when something changed, to keep `status()` free)."""
        if self._axis_state is None:
            return  # no heartbeat yet: stays UNKNOWN
        stamp = alive_stamp_s if alive_stamp_s is not None else self._status.alive_stamp_s
        code, text = self._bring_up.error(self._axis_error)
        self._status = DriveStatus(
            armed=self._enable.armed,
            state=self._bring_up.state_name(self._axis_state),
            error_code=code,
            error_text=text,
            alive_stamp_s=stamp,
            info=self._bring_up.describe(),
            rebooted=self._rebooted,
        )
