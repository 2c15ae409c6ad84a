"""The plant driven by emulated RoboClaws: the robot of the `roboclaw` family, reached in-process.

`RoboclawSimRobot.handle(request) -> reply` is the byte-level entry used in lock-step (it is its
own in-process link); `sim_bus.roboclaw.pty_server.PtyRoboclawServer` serves the same robot on a
pseudo-terminal in real time.

Faults (`sim_bus.faults.FaultInjector`, the config's sim.faults keys) mean here:
drop_fraction: replies lost; delay_s: replies late by that much (`reply_delay_s`, applied by
the transport or the pty server); corrupt_fraction: replies with a bad CRC (corrupt_mode
"length": one byte short instead); bus_stopped: the port vanishes (`port_open` is False and
nothing is answered; the pty server closes the pty and removes its link, and reopens a new one
when it clears); silence: the controller serving a listed wheel answers nothing (it still
obeys); error: the listed wheels' channels report a driver fault and their motors stop.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field

from sim_bus.faults import WHEELS, FaultInjector, FaultParams
from sim_bus.ground import GroundParams
from sim_bus.plant import Plant, WheelParams
from sim_bus.pose_fixes import PoseFixParams, PoseFixSource, SimFix
from sim_bus.roboclaw.controller import ChannelMount, ChannelSim, RoboclawControllerSim
from sim_bus.roboclaw.protocol import PacketParser
from sim_bus.sampling import angle_sampler


@dataclass(frozen=True, slots=True)
class RoboclawSimParams:
    """Everything the RoboClaw robot needs, as plain values."""

    right_wheel: WheelParams = field(default_factory=WheelParams)
    left_wheel: WheelParams = field(default_factory=WheelParams)
    track_half_width_m: float = 0.32
    start_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    right: ChannelMount = field(default_factory=lambda: ChannelMount(channel="M1", direction=1))
    left: ChannelMount = field(default_factory=lambda: ChannelMount(channel="M2", direction=-1))
    start_counts: int = 0  # encoder registers at power-up (near 2**32 to exercise wraps)
    max_step_s: float = 0.01  # longest plant integration step [s]
    faults: FaultParams = field(default_factory=FaultParams)
    ground: GroundParams = field(default_factory=GroundParams)  # slip noise and slip events
    pose_fixes: PoseFixParams | None = None  # a simulated external pose reference (take_fixes)

    def mount(self, wheel: str) -> ChannelMount:
        return self.right if wheel == "right" else self.left


class RoboclawSimRobot:
    """The plant driven by emulated RoboClaws, reached byte by byte through `handle`.

    Lock-step: `advance_to(t_s)` integrates the plant (stopping at serial-timeout instants);
    `handle(request)` answers at the current simulated time. Thread safety: one lock around
    both, so a pty server thread and readers elsewhere can share a robot.
    """

    def __init__(self, params: RoboclawSimParams, faults: FaultInjector | None = None) -> None:
        if params.right.address == params.left.address and params.right.channel == params.left.channel:
            raise ValueError(f"right and left share address 0x{params.right.address:02X} {params.right.channel}")
        for wheel in WHEELS:
            mount, wp = params.mount(wheel), (params.right_wheel if wheel == "right" else params.left_wheel)
            if mount.channel not in ("M1", "M2"):
                raise ValueError(f"{wheel}: channel must be M1 or M2, got {mount.channel!r}")
            if not math.isclose(mount.gear_ratio, wp.gear_ratio, rel_tol=1e-12):
                raise ValueError(f"{wheel}: mount gear_ratio {mount.gear_ratio} differs from the wheel's "
                                 f"{wp.gear_ratio}")
            if mount.counts_per_rev < 1:
                raise ValueError(f"{wheel}: counts_per_rev must be >= 1")
        self.params = params
        self.faults = faults if faults is not None else FaultInjector(params.faults)
        self.plant = Plant(params.right_wheel, params.left_wheel, params.track_half_width_m, params.start_pose,
                           params.ground)
        self._fixes = PoseFixSource(params.pose_fixes) if params.pose_fixes is not None else None
        if self._fixes is not None:
            self._fixes.observe(0.0, self.plant.pose)
        self._lock = threading.RLock()
        self._t_s = 0.0
        by_address: dict[int, dict[str, ChannelSim]] = {}
        self._wheel_channels: dict[str, tuple[int, str]] = {}
        for wheel in WHEELS:
            mount = params.mount(wheel)
            by_address.setdefault(mount.address, {})[mount.channel] = ChannelSim(
                wheel, mount, angle_sampler(self.plant, wheel), params.start_counts)
            self._wheel_channels[wheel] = (mount.address, mount.channel)
        self.controllers = {a: RoboclawControllerSim(a, chs) for a, chs in by_address.items()}
        self._parser = PacketParser()
        self._counters: dict[str, int] = {"rx_other": 0, "rx_port_closed": 0, "tx_replies": 0, "tx_dropped": 0,
                                          "tx_silenced": 0, "tx_corrupted": 0}

    # --- observation -------------------------------------------------------------------------
    @property
    def link(self) -> RoboclawSimRobot:
        """What build_hardware needs to reach this robot in-process: the robot itself."""
        return self

    @property
    def t_s(self) -> float:
        return self._t_s

    @property
    def truth_pose(self) -> tuple[float, float, float]:
        with self._lock:
            return self.plant.pose

    def set_pose(self, x_m: float, y_m: float, theta_rad: float) -> None:
        with self._lock:
            self.plant.set_pose(x_m, y_m, theta_rad)
            if self._fixes is not None:
                self._fixes.moved(self._t_s, self.plant.pose)

    @property
    def port_open(self) -> bool:
        """False while the bus_stopped fault has the port vanished."""
        return not self.faults.bus_stopped

    def reply_delay_s(self) -> float:
        """Extra latency of every reply now [s] (the delay_s fault)."""
        return self.faults.delay_s

    def speed_commands(self) -> int:
        """Speed packets (35/36/37) accepted so far, all controllers."""
        with self._lock:
            return sum(c.counters["speed_commands"] for c in self.controllers.values())

    def speed_command_rate_hz(self) -> float:
        """Speed packets per second of simulated time between the first and the last one (all controllers)."""
        with self._lock:
            firsts = [c.first_speed_command_s for c in self.controllers.values() if c.first_speed_command_s is not None]
            lasts = [c.last_speed_command_s for c in self.controllers.values() if c.last_speed_command_s is not None]
            n = sum(c.counters["speed_commands"] for c in self.controllers.values())
        if n < 2 or not firsts:
            return 0.0
        span_s = max(lasts) - min(firsts)
        return (n - 1) / span_s if span_s > 0 else 0.0

    def take_fixes(self) -> list[SimFix]:
        """The simulated pose fixes that have arrived by now (sim time), oldest arrival first; [] without a source."""
        with self._lock:
            return [] if self._fixes is None else self._fixes.take_due(self._t_s)

    def counters(self) -> dict[str, int]:
        """Robot counters plus each controller's, prefixed by its address ("0x80.crc_errors")."""
        with self._lock:
            out = dict(self._counters)
            for address, ctl in self.controllers.items():
                out.update({f"0x{address:02X}.{k}": v for k, v in ctl.counters.items()})
            return out

    def wheel_command_counts_s(self, wheel: str) -> int:
        """The speed target the wheel's controller holds now [counts/s]."""
        address, channel = self._wheel_channels[wheel]
        with self._lock:
            return self.controllers[address].channels[channel].target_counts_s

    def serial_timeout_s(self, wheel: str) -> float:
        """The serial timeout set on the wheel's controller [s] (0: disabled)."""
        with self._lock:
            return self.controllers[self._wheel_channels[wheel][0]].serial_timeout_s

    # --- stepping ----------------------------------------------------------------------------
    def advance_to(self, t_s: float) -> None:
        """Integrate the plant up to t_s [s], applying serial timeouts at their instants."""
        with self._lock:
            self._sync_faults()
            max_step = self.params.max_step_s
            while self._t_s < t_s:
                self._apply_commands()
                nxt = min(t_s, self._t_s + max_step, *(c.next_timeout_s() for c in self.controllers.values()))
                if nxt <= self._t_s:
                    nxt = min(t_s, self._t_s + max_step)
                if nxt > t_s - 1e-9:
                    nxt = t_s
                self.plant.step(nxt - self._t_s)
                self._t_s = nxt
                if self._fixes is not None:
                    self._fixes.observe(nxt, self.plant.pose)
            self._apply_commands()

    def _apply_commands(self) -> None:
        for ctl in self.controllers.values():
            ctl.check_timeout(self._t_s)
        cmd: dict[str, float] = {}
        for wheel, (address, channel) in self._wheel_channels.items():
            cmd[wheel] = self.controllers[address].wheel_command_rad_s(channel)
        self.plant.set_wheel_command(cmd["right"], cmd["left"])

    def _sync_faults(self) -> None:
        for wheel in self.faults.take_reboots():  # one controller serves both channels: both restart
            self.controllers[self._wheel_channels[wheel][0]].reboot()
        for wheel, (address, channel) in self._wheel_channels.items():
            self.controllers[address].set_fault(channel, self.faults.is_errored(wheel))

    def _silenced(self, address: int) -> bool:
        return any(self.faults.is_silenced(w) for w, (a, _) in self._wheel_channels.items() if a == address)

    # --- bytes in, bytes out -------------------------------------------------------------------
    def handle(self, request: bytes) -> bytes:
        """The bytes a RoboClaw bus answers to `request` (whole packets) now, faults applied."""
        with self._lock:
            self._sync_faults()
            if self.faults.bus_stopped:
                self._counters["rx_port_closed"] += 1
                return b""
            self._parser.reset()
            out = bytearray()
            for packet in self._parser.feed(request):
                out += self._handle_packet(packet)
            self._apply_commands()
            return bytes(out)

    def _handle_packet(self, packet: bytes) -> bytes:
        ctl = self.controllers.get(packet[0])
        if ctl is None:
            self._counters["rx_other"] += 1
            return b""
        reply = ctl.handle_packet(packet, self._t_s)
        if reply is None:
            return b""
        faults = self.faults
        fate = faults.tx_fate(silenced=self._silenced(ctl.address), corruptible=True)
        if fate != "send":
            self._counters[f"tx_{fate}"] += 1
        if fate in ("silenced", "dropped"):
            return b""
        if fate == "corrupted":
            # "length": one byte short; otherwise a flipped bit in the last byte: a bad CRC (ACK 0xFF -> 0xFE)
            short = faults.corrupt_mode == "length"
            reply = reply[:-1] if short else reply[:-1] + bytes((reply[-1] ^ 0x01,))
        self._counters["tx_replies"] += 1
        return reply
