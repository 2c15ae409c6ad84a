"""One emulated RoboClaw controller and its motor channels, answering packet-serial requests.

Commands (`sim_bus.roboclaw.protocol`): 14 serial timeout (u8, 100 ms units, 0 disables;
power-up value here: 0): with no packet for that long both motors stop; 15 reads it back;
16/17 encoder u32 + status (bit0 underflow, bit1 direction, bit2 overflow; wrap bits cleared
by the read); 78 both encoders (u32, u32, no status); 79 both speeds (i32 counts/s); 108 both
"average" speeds (emulated as the same instantaneous value); 20 reset both encoders;
35/36/37 signed speed M1/M2/both (i32 counts/s); 90 status (u32; M1 0x40 / M2 0x80 driver
fault are the bits the `error` fault raises). Set-up and monitoring reads of Basicmicro's own
libraries: 21 version (`version`, text + "\n" + NUL, the CRC over the NUL too); 18/19 speed
and 30/31 raw ("ISpeed") speed of one channel (i32 counts/s + direction byte, 1 backwards);
24/25 main / logic battery (u16, 0.1 V: `main_battery_v`, `logic_battery_v`); 47 buffer
lengths (0x80 0x80: speed commands are not buffered, so both are always empty).

Emulation limits: the controller's velocity PID is ideal (the motor follows its counts/s command
through the plant's first-order lag); 79 returns the exact speed rounded to a count/s rather than
a 1/300 s count difference (a real RoboClaw's value moves in steps of 300 counts/s).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass

from sim_bus.mounting import TWO_PI
from sim_bus.roboclaw.protocol import (
    ACK,
    BUFFER_EMPTY,
    CMD_READ_AVERAGE_SPEEDS,
    CMD_READ_BUFFERS,
    CMD_READ_ENCODER_M1,
    CMD_READ_ENCODER_M2,
    CMD_READ_ENCODERS,
    CMD_READ_LOGIC_BATTERY,
    CMD_READ_MAIN_BATTERY,
    CMD_READ_RAW_SPEED_M1,
    CMD_READ_RAW_SPEED_M2,
    CMD_READ_SERIAL_TIMEOUT,
    CMD_READ_SPEED_M1,
    CMD_READ_SPEED_M2,
    CMD_READ_SPEEDS,
    CMD_READ_STATUS,
    CMD_READ_VERSION,
    CMD_RESET_ENCODERS,
    CMD_SET_SERIAL_TIMEOUT,
    CMD_SPEED_M1,
    CMD_SPEED_M1M2,
    CMD_SPEED_M2,
    DRIVER_FAULT_BITS,
    ENC_DIRECTION,
    ENC_OVERFLOW,
    ENC_UNDERFLOW,
    READ_COMMANDS,
    SPEED_COMMANDS,
    WRITE_LENGTHS,
    read_reply,
    write_is_valid,
)
from sim_bus.sampling import SampleFn

DEFAULT_VERSION = b"USB Roboclaw 2x15a v4.2.8\n"  # 21's text as a 2x15A on USB answers it
# 18/19 and 30/31 -> the channel: the emulated speed is exact, so the "raw" 1/300 s one is the same
_ONE_CHANNEL_SPEEDS = {CMD_READ_SPEED_M1: "M1", CMD_READ_SPEED_M2: "M2",
                       CMD_READ_RAW_SPEED_M1: "M1", CMD_READ_RAW_SPEED_M2: "M2"}


@dataclass(frozen=True, slots=True)
class ChannelMount:
    """Where a wheel's motor is wired: controller address, channel, and its gear and encoder."""

    address: int = 0x80
    channel: str = "M1"
    gear_ratio: float = 1.0  # motor turns per wheel turn
    direction: int = 1  # +1: positive counts drive the wheel forward
    counts_per_rev: int = 4096  # quadrature counts per motor turn (the true encoder)


class ChannelSim:
    """One motor channel: its encoder register (with wrap bits) and its speed target."""

    def __init__(self, wheel: str, mount: ChannelMount, state: SampleFn, start_counts: int) -> None:
        self.wheel = wheel
        self.mount = mount
        self._state = state  # (wheel angle [rad], wheel speed [rad/s]) ground truth
        self._counts_per_wheel_rad = mount.counts_per_rev * mount.gear_ratio * mount.direction / TWO_PI
        self.offset = start_counts
        self._last_read_wrap = self.counts() >> 32
        self.target_counts_s = 0

    def counts(self) -> int:
        """The encoder count, unbounded (the register holds it modulo 2**32).

        The encoder's phase at power-up is half a count (the mean of a random phase): the count
        is the nearest whole count, so a mirrored motor's reading is not biased against the other's.
        """
        angle_rad, _ = self._state()
        return math.floor(angle_rad * self._counts_per_wheel_rad + 0.5) + self.offset

    def speed_counts_s(self) -> int:
        _, speed_rad_s = self._state()
        return round(speed_rad_s * self._counts_per_wheel_rad)

    def read_encoder(self) -> tuple[int, int]:
        """(u32 register, status byte); the read clears the wrap bits."""
        counts = self.counts()
        wrap = counts >> 32  # floor division: -1 below zero
        status = 0
        if wrap > self._last_read_wrap:
            status |= ENC_OVERFLOW
        elif wrap < self._last_read_wrap:
            status |= ENC_UNDERFLOW
        self._last_read_wrap = wrap
        if self.speed_counts_s() < 0:
            status |= ENC_DIRECTION
        return counts & 0xFFFFFFFF, status

    def reset_encoder(self) -> None:
        self.offset -= self.counts()
        self._last_read_wrap = 0

    def wheel_command_rad_s(self) -> float:
        return self.target_counts_s / self._counts_per_wheel_rad


class RoboclawControllerSim:
    """One emulated controller: decodes requests, answers them, stops on its serial timeout."""

    def __init__(self, address: int, channels: dict[str, ChannelSim]) -> None:
        self.address = address
        self.channels = channels
        self.serial_timeout_s = 0.0  # power-up: disabled
        self.version = DEFAULT_VERSION  # what 21 answers (without the NUL); tests set another controller's
        self.main_battery_v = 12.0
        self.logic_battery_v = 5.0
        self.last_packet_s: float | None = None
        self.fault_bits = 0  # driver-fault bits raised by the `error` fault
        self.first_speed_command_s: float | None = None  # simulated time of the first speed packet
        self.last_speed_command_s: float | None = None
        self.counters: dict[str, int] = {"packets": 0, "speed_commands": 0, "crc_errors": 0, "unknown": 0,
                                         "serial_timeouts": 0}
        self._writes: dict[int, Callable[[bytes], None]] = {
            CMD_SET_SERIAL_TIMEOUT: self._set_serial_timeout,
            CMD_RESET_ENCODERS: self._reset_encoders,
            CMD_SPEED_M1: lambda data: self._set_target("M1", struct.unpack(">i", data)[0]),
            CMD_SPEED_M2: lambda data: self._set_target("M2", struct.unpack(">i", data)[0]),
            CMD_SPEED_M1M2: self._set_both_targets,
        }

    def _channel(self, name: str) -> ChannelSim | None:
        return self.channels.get(name)

    def set_fault(self, channel: str, active: bool) -> None:
        bit = DRIVER_FAULT_BITS[channel]
        if active and not self.fault_bits & bit:
            ch = self._channel(channel)
            if ch is not None:
                ch.target_counts_s = 0  # a driver fault stops the motor; it does not resume by itself
        self.fault_bits = (self.fault_bits | bit) if active else (self.fault_bits & ~bit)

    def status_bits(self) -> int:
        return self.fault_bits

    def reboot(self) -> None:
        """Restart as after a brown-out: both encoders count from 0, motors stopped, serial timeout
        back to its power-up value (disabled: it was not saved to EEPROM)."""
        for ch in self.channels.values():
            ch.reset_encoder()
            ch.target_counts_s = 0
        self.serial_timeout_s = 0.0
        self.last_packet_s = None
        self.counters["reboots"] = self.counters.get("reboots", 0) + 1

    def next_timeout_s(self) -> float:
        """When the serial timeout will stop the motors [s], inf if it cannot."""
        if self.serial_timeout_s <= 0.0 or self.last_packet_s is None:
            return math.inf
        if all(ch.target_counts_s == 0 for ch in self.channels.values()):
            return math.inf
        return self.last_packet_s + self.serial_timeout_s

    def check_timeout(self, now_s: float) -> None:
        if now_s >= self.next_timeout_s() - 1e-9:
            self.counters["serial_timeouts"] += 1
            for ch in self.channels.values():
                ch.target_counts_s = 0

    def wheel_command_rad_s(self, channel: str) -> float:
        ch = self.channels[channel]
        if self.fault_bits & DRIVER_FAULT_BITS[channel]:
            return 0.0
        return ch.wheel_command_rad_s()

    def handle_packet(self, packet: bytes, now_s: float) -> bytes | None:
        """The reply to one complete request, or None when a RoboClaw would stay silent."""
        command = packet[1]
        if command in WRITE_LENGTHS:
            if not write_is_valid(packet):
                self.counters["crc_errors"] += 1
                return None
            self._accept(now_s)
            self._write(command, packet[2:-2], now_s)
            return ACK
        if command in READ_COMMANDS and len(packet) == 2:
            self._accept(now_s)
            return read_reply(packet, self._read(command))
        self.counters["unknown"] += 1
        return None

    def _accept(self, now_s: float) -> None:
        self.counters["packets"] += 1
        self.last_packet_s = now_s

    # --- writes --------------------------------------------------------------------------------
    def _write(self, command: int, data: bytes, now_s: float) -> None:
        if command in SPEED_COMMANDS:
            self.counters["speed_commands"] += 1
            if self.first_speed_command_s is None:
                self.first_speed_command_s = now_s
            self.last_speed_command_s = now_s
        self._writes[command](data)

    def _set_serial_timeout(self, data: bytes) -> None:
        self.serial_timeout_s = data[0] * 0.1

    def _reset_encoders(self, data: bytes) -> None:
        for ch in self.channels.values():
            ch.reset_encoder()

    def _set_both_targets(self, data: bytes) -> None:
        m1, m2 = struct.unpack(">ii", data)
        self._set_target("M1", m1)
        self._set_target("M2", m2)

    def _set_target(self, channel: str, counts_s: int) -> None:
        ch = self._channel(channel)
        if ch is not None and not self.fault_bits & DRIVER_FAULT_BITS[channel]:
            ch.target_counts_s = counts_s

    # --- reads ---------------------------------------------------------------------------------
    def _encoder(self, channel: str) -> tuple[int, int]:
        ch = self._channel(channel)
        return ch.read_encoder() if ch is not None else (0, 0)

    def _speed(self, channel: str) -> int:
        ch = self._channel(channel)
        return ch.speed_counts_s() if ch is not None else 0

    def _read(self, command: int) -> bytes:
        if command == CMD_READ_SERIAL_TIMEOUT:
            return bytes((round(self.serial_timeout_s * 10.0),))
        if command in (CMD_READ_ENCODER_M1, CMD_READ_ENCODER_M2):
            raw, status = self._encoder("M1" if command == CMD_READ_ENCODER_M1 else "M2")
            return struct.pack(">IB", raw, status)
        if command == CMD_READ_ENCODERS:
            return struct.pack(">II", self._encoder("M1")[0], self._encoder("M2")[0])
        if command in (CMD_READ_SPEEDS, CMD_READ_AVERAGE_SPEEDS):
            return struct.pack(">ii", self._speed("M1"), self._speed("M2"))
        if command in _ONE_CHANNEL_SPEEDS:
            speed = self._speed(_ONE_CHANNEL_SPEEDS[command])
            return struct.pack(">iB", speed, 1 if speed < 0 else 0)
        if command == CMD_READ_VERSION:
            return self.version + b"\0"
        if command in (CMD_READ_MAIN_BATTERY, CMD_READ_LOGIC_BATTERY):
            volts = self.main_battery_v if command == CMD_READ_MAIN_BATTERY else self.logic_battery_v
            return struct.pack(">H", round(volts * 10.0))
        if command == CMD_READ_BUFFERS:
            return bytes((BUFFER_EMPTY, BUFFER_EMPTY))
        assert command == CMD_READ_STATUS
        return struct.pack(">I", self.status_bits())
