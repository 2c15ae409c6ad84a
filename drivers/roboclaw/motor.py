"""`RoboclawMotor`: one RoboClaw motor channel driving one wheel, a `drivers.base.WheelDrive`.

Units: wheel rad and rad/s outward; encoder counts and counts/s on the wire, through
counts_per_rev (quadrature counts per motor turn), gear_ratio (motor turns per wheel turn) and
direction (+1/-1).
"""

from __future__ import annotations

import math

from drivers.base import DriveStatus, WheelFeedback
from drivers.common import STATUS_BEFORE_CONTACT, EnableLatch, WheelScaling
from drivers.roboclaw.controller import Channel, Sample, Snapshot
from drivers.roboclaw.identity import DEFAULT_EXPECTED_VERSION, ERROR_IDENTITY
from drivers.roboclaw.port import RoboclawPort
from drivers.roboclaw.protocol import channel_error_mask, describe_status

__all__ = ["RoboclawMotor"]


class RoboclawMotor:
    """One RoboClaw motor channel driving one wheel; implements `drivers.base.WheelDrive`.

    Every method returns at once: the speed set in a cycle goes out at the port's `end_cycle`,
    feedback and status come in at the port's `poll`.

    armed: true once the bring-up started by `request_enable` (14 serial timeout, 90 status,
    37 zero speeds) was acknowledged and while no error bit of this channel is set; it drops on
    an error bit, on `disable`, and on a port loss, and comes back only through request_enable.
    Speeds set while not armed go out as zero. Nothing at all goes to the controller until it
    proved its identity after the latest (re)open (`drivers.roboclaw.identity`); a controller
    that is not the expected one is a definitive refusal (error ERROR_IDENTITY, `refused`).
    """

    def __init__(
        self,
        name: str,
        port: RoboclawPort,
        address: int,
        channel: Channel,
        counts_per_rev: int,
        gear_ratio: float = 1.0,
        direction: int = 1,
        serial_timeout_s: float = 0.5,
        expected_version: str = DEFAULT_EXPECTED_VERSION,
    ) -> None:
        """name: the wheel ("right" or "left"); address: 0x80..0x87; channel: "M1" or "M2".

        counts_per_rev: quadrature encoder counts per motor turn; gear_ratio: motor turns per
        wheel turn; direction: +1 if positive counts drive the wheel forward, -1 if mirrored;
        serial_timeout_s: the controller's own timeout [s] set at bring-up (0.1..25.5);
        expected_version: a part of the controller's Read Version text (case-insensitive, "" any).
        """
        if not 0x80 <= address <= 0x87:
            raise ValueError(f"{name}: RoboClaw address must be 0x80..0x87, got 0x{address:X}")
        if channel not in ("M1", "M2"):
            raise ValueError(f"{name}: channel must be 'M1' or 'M2', got {channel!r}")
        # wheel rad per count is 1 / counts per wheel rad (the order this driver has always used)
        scaling = WheelScaling(name, gear_ratio, direction, counts_per_rev=counts_per_rev, reciprocal="to_wheel")
        if not 0.1 <= serial_timeout_s <= 25.5:
            raise ValueError(f"{name}: serial_timeout_s must be 0.1..25.5 s, got {serial_timeout_s!r}")
        self.name = name
        self.address = address
        self.channel: Channel = channel
        self.counts_per_rev = counts_per_rev
        self.gear_ratio = scaling.gear_ratio
        self.direction = direction
        self.serial_timeout_s = serial_timeout_s
        self.expected_version = expected_version
        self._scaling = scaling
        self._error_mask = channel_error_mask(channel)
        self._port = port
        self._ctl = port._attach(self)
        self._cmd_counts_s: int | None = None
        self._origin: int | None = None
        self._last_sample: Sample | None = None
        self._feedback: WheelFeedback | None = None
        self._status = STATUS_BEFORE_CONTACT
        self._enable = EnableLatch()
        self._enable_gen = 0  # the bring-up this arming waits for
        self._enable_loss_count = 0  # port losses seen when it was requested: a newer one drops it
        self._enable_restarts = 0  # controller resets seen when it was requested: a newer one is a reboot

    # --- WheelDrive ----------------------------------------------------------------------------
    def request_enable(self, now_s: float) -> None:
        """Queue the bring-up (serial timeout, status read, zero speeds); armed follows its acks."""
        self._enable_gen = self._port._request_bringup(self._ctl)
        self._enable.request()
        self._enable_loss_count = self._ctl.loss_count
        self._enable_restarts = self._ctl.restarts
        self._cmd_counts_s = 0

    def set_wheel_speed(self, wheel_speed_rad_s: float, now_s: float) -> None:
        """Command a wheel speed [rad/s] = counts/s * 2π / (counts_per_rev * gear * dir); zero unless armed."""
        if not math.isfinite(wheel_speed_rad_s):
            raise ValueError(f"{self.name}: wheel speed must be finite, got {wheel_speed_rad_s!r}")
        self._cmd_counts_s = self.counts_per_s(wheel_speed_rad_s) if self._enable.armed else 0

    def feedback(self) -> WheelFeedback | None:
        """Latest wheel angle [rad] (from the first reading), speed [rad/s] and receive time [s]."""
        return self._feedback

    def status(self) -> DriveStatus:
        """armed, state (UNKNOWN, IDENTIFYING, WRONG_CONTROLLER, DISARMED, ARMING, SPEED_CONTROL, ERROR,
        PORT_LOST), this channel's error bits and names, and the time of the controller's last good reply [s]."""
        return self._status

    def disable(self, now_s: float) -> None:
        """Zero speed (RoboClaw has no idle state in speed mode: zero holds the motor) and disarm."""
        self._enable.drop()
        self._cmd_counts_s = 0

    def forget_commands(self) -> None:
        """Drop this cycle's speed and the controller's command not yet sent (both motors: one packet)."""
        self._cmd_counts_s = None
        self._port._forget(self._ctl)

    # --- RoboClaw extras ----------------------------------------------------------------------
    def counts_per_s(self, wheel_speed_rad_s: float) -> int:
        """The command 37 value [counts/s] for a wheel speed [rad/s]."""
        return round(self._scaling.to_motor(wheel_speed_rad_s))

    # --- port side -----------------------------------------------------------------------------
    def _take_command(self) -> int | None:
        cmd, self._cmd_counts_s = self._cmd_counts_s, None
        return cmd

    def _take(self, snap: Snapshot) -> None:
        sample = snap.samples.get(self.channel)
        if sample is not None and sample is not self._last_sample:
            self._last_sample = sample
            if self._origin is None:
                self._origin = sample.count
            self._feedback = WheelFeedback(
                angle_rad=self._scaling.to_wheel(sample.count - self._origin),
                speed_rad_s=self._scaling.to_wheel(sample.speed_counts_s),
                stamp_s=sample.stamp_s,
            )
        errors = (snap.status_bits or 0) & self._error_mask
        rebooted = "encoder counts restarted at 0" if snap.restarts != self._enable_restarts else ""
        if self._enable.requested:
            if snap.loss_count != self._enable_loss_count or rebooted:
                self._enable.drop()  # port lost or controller reset since the request: re-arm deliberately only
            else:
                ok = not errors and snap.identity_error is None
                self._enable.update(ok, may_arm=snap.bringup_done >= self._enable_gen)
        if snap.alive_stamp_s is None and not snap.port_lost:
            self._status = STATUS_BEFORE_CONTACT
            return
        armed = self._enable.armed
        state = self._state_name(snap, errors)
        code = ERROR_IDENTITY if snap.identity_error is not None else errors
        st = self._status
        if (st.armed, st.state, st.error_code, st.alive_stamp_s, st.rebooted) != (
                armed, state, code, snap.alive_stamp_s, rebooted):
            text = describe_status(errors) if errors else ("serial port lost" if snap.port_lost else "")
            self._status = DriveStatus(
                armed=armed,
                state=state,
                error_code=code,
                error_text=snap.identity_error or text,
                alive_stamp_s=snap.alive_stamp_s,
                refused=snap.identity_error is not None,
                rebooted=rebooted,
            )

    def _state_name(self, snap: Snapshot, errors: int) -> str:
        if snap.port_lost:
            return "PORT_LOST"
        if snap.identity_error is not None:
            return "WRONG_CONTROLLER"
        if snap.version is None:
            return "IDENTIFYING"
        if errors:
            return "ERROR"
        if self._enable.armed:
            return "SPEED_CONTROL"
        if self._enable.requested:
            return "ARMING"
        return "DISARMED"
