"""What the CAN drive backends (odrive, cia402) share: one python-can bus, one CanPort, one simulator.

Real: the `bus` section opened with python-can, both wheels' drives on one CanPort, which
rebuilds the bus with the same section after a loss (can_links.py).
Lock-step (`simulate`): sim_bus's SimRobot on a fresh in-process python-can `virtual` channel.
Real time (`run` with a `sim` section and a virtual bus): the SimRobot in this process, advanced
by the control thread. `wmr-drive sim`: the SimRobot behind a socketcand hub.
A subclass supplies one wheel's drive and its simulated twin (`_open_drive`, `_sim_mount`).
"""

from __future__ import annotations

import os
import threading
import time
import uuid
from abc import abstractmethod
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import partial
from typing import TYPE_CHECKING, Any

import can

from drivers.base import WheelDrive
from drivers.can_port import CanPort
from wmr_drive.backends.base import (
    WHEELS,
    Backend,
    EmbeddedSim,
    FixPublishing,
    Hardware,
    LockstepSim,
    SimLink,
    sim_of,
)
from wmr_drive.backends.can_links import link_name, rebuild_plan
from wmr_drive.backends.sim_params import (
    fix_publishing,
    fixes_on_monotonic,
    sim_fault_params,
    sim_ground_params,
    sim_pose_fix_params,
    sim_track_half_width_m,
    sim_wheel_params,
    sim_wiring,
)
from wmr_drive.config import Config, ConfigError
from wmr_drive.config.base import WheelName
from wmr_drive.config.sim import WheelTruth

if TYPE_CHECKING:
    from sim_bus.cia402 import Cia402Mount
    from sim_bus.odrive import AxisMount
    from sim_bus.robot import SimParams


@dataclass(frozen=True)
class VirtualCanLink(SimLink):
    """The lock-step simulator's in-process python-can `virtual` channel.

    open_bus(channel): opens the daemon's end (and every rebuild of it after a loss); None:
    sim_bus.virtual_fast.open_virtual. Tests put an adapter with faults here.
    """

    channel: str
    open_bus: Callable[[str], can.BusABC] | None = field(default=None, compare=False)


def open_bus(bus_kwargs: Mapping[str, Any], source: str = "bus") -> can.BusABC:
    """can.Bus(**bus_kwargs) with a message that names the config section on failure."""
    try:
        return can.Bus(**dict(bus_kwargs))
    except (can.CanError, OSError, ValueError, TypeError, ImportError) as exc:
        raise ConfigError(f"{source}: cannot open CAN bus {dict(bus_kwargs)}: {exc}") from None


def open_frame_logger(path: str | None) -> can.Listener | None:
    if not path:
        return None
    try:
        return can.Logger(path)
    except (ValueError, OSError) as exc:
        raise ConfigError(f"--can-log {path}: {exc}") from None


class CanBackend(Backend):
    """Base of the CAN drive types; `_open_drive` and `_sim_mount` are the drive type's own part."""

    def __init__(self, cfg: Config) -> None:
        self._cfg = cfg

    @abstractmethod
    def _open_drive(self, wheel: WheelName, port: CanPort) -> WheelDrive:
        """The drive of `wheel` on `port`; ConfigError naming its key when its settings are refused."""

    @abstractmethod
    def _sim_mount(self, truth: WheelTruth) -> AxisMount | Cia402Mount:
        """The emulated drive that turns a wheel built as `truth` says: the device of
        drives.<truth.drive> on node truth.key[0], with the true gear and direction."""

    # ------------------------------------------------------------------------ real drives
    def build_hardware(self, *, sim_link: SimLink | None = None, can_log: str | None = None,
                       clock: Callable[[], float] = time.monotonic) -> Hardware:
        """Open the bus (the config's, or the lock-step virtual channel `sim_link`) and both drives."""
        if sim_link is not None:
            if not isinstance(sim_link, VirtualCanLink):
                raise TypeError(f"{type(self).__name__}: cannot reach the drives through {sim_link!r}")
            from sim_bus.virtual_fast import open_virtual

            open_one = sim_link.open_bus or open_virtual  # lock-step: python-can's virtual bus, cheaper copies
            bus = open_one(sim_link.channel)
            port = CanPort(bus, frame_logger=open_frame_logger(can_log), name=f"CAN virtual {sim_link.channel}",
                           bus_factory=partial(open_one, sim_link.channel), threaded_rebuild=False)
        else:
            bus = open_bus(self._cfg.bus)
            factory, silence_s = rebuild_plan(self._cfg.bus)
            port = CanPort(bus, frame_logger=open_frame_logger(can_log), bus_factory=factory,
                           silence_timeout_s=silence_s, name=link_name(self._cfg.bus))
        try:
            drives = [self._open_drive(wheel, port) for wheel in WHEELS]
        except BaseException:
            port.close()
            raise
        return Hardware(drives[0], drives[1], [port], [port.close])

    # ------------------------------------------------------------------------ simulated robot
    def sim_params(self) -> SimParams:
        """The simulator's plain parameters from the `sim` and `drives` sections."""
        from sim_bus.robot import SimParams

        cfg = self._cfg
        sim = sim_of(cfg)
        truth = sim_wiring(cfg, sim)  # which drive turns which wheel, which way, with which gear
        mounts = {wheel: self._sim_mount(truth[wheel]) for wheel in WHEELS}
        wheels = {wheel: sim_wheel_params(sim, wheel, mounts[wheel].gear_ratio, sim.encoder_counts_per_rev)
                  for wheel in WHEELS}
        return SimParams(
            right_wheel=wheels["right"],
            left_wheel=wheels["left"],
            track_half_width_m=sim_track_half_width_m(cfg, sim),
            start_pose=sim.start_pose,
            right_axis=mounts["right"],
            left_axis=mounts["left"],
            heartbeat_period_s=sim.heartbeat_period_s,
            encoder_period_s=sim.encoder_period_s,
            watchdog_timeout_s=sim.watchdog_timeout_s,
            bus_voltage_v=sim.bus_voltage_v,
            faults=sim_fault_params(sim),
            ground=sim_ground_params(sim),
            pose_fixes=sim_pose_fix_params(sim),
        )

    @contextmanager
    def lockstep_sim(self, channel: str | None = None) -> Iterator[LockstepSim]:
        """A SimRobot on a fresh in-process virtual channel (or `channel`), reached by a VirtualCanLink."""
        from sim_bus.robot import SimRobot
        from sim_bus.virtual_fast import open_virtual

        # Ends in "can1": CAN log writers read a trailing number as the channel (a uuid digit run
        # would overflow BLF's 16-bit channel field).
        channel = channel or f"wmr-simulate-{os.getpid()}-{uuid.uuid4().hex[:8]}-can1"
        bus = open_virtual(channel)
        try:
            yield LockstepSim(robot=SimRobot(self.sim_params(), bus), link=VirtualCanLink(channel))
        finally:
            bus.shutdown()

    @contextmanager
    def embedded_sim(self) -> Iterator[EmbeddedSim | None]:
        """With a `sim` section and a virtual bus, the simulated robot runs in this process.

        It is advanced by the control thread right before each read (EmbeddedSim.step), on the
        monotonic clock: no simulator thread competes for the GIL, and a process that was not
        scheduled for a while still finds the feedback the drives sent meanwhile, as with real drives.
        """
        cfg = self._cfg
        if cfg.sim is None or cfg.bus.get("interface") != "virtual":
            yield None
            return
        from sim_bus.robot import SimRobot

        bus = can.Bus(interface="virtual", channel=cfg.bus.get("channel", "wmr"))
        try:
            robot = SimRobot(self.sim_params(), bus)
            t0_s = time.monotonic()

            def step(now_s: float) -> None:
                robot.advance_to(max(0.0, now_s - t0_s))

            # The daemon opens its own bus on the same channel.
            yield EmbeddedSim(link=None, step=step, take_fixes=fixes_on_monotonic(robot.take_fixes, lambda: t0_s)
                              if robot.params.pose_fixes is not None else None)
        finally:
            bus.shutdown()

    def serve_sim(self, stop: threading.Event, publish_fixes: FixPublishing | None = None) -> int:
        """`wmr-drive sim`: the simulated robot in real time behind a socketcand hub."""
        from sim_bus.runner import SimServer

        sim = sim_of(self._cfg, "`wmr-drive sim`")
        try:
            server = SimServer(self.sim_params(), sim.hub.host, sim.hub.port, bus_name=sim.hub.channel)
        except OSError as exc:
            raise ConfigError(f"sim.hub: cannot listen on {sim.hub.host}:{sim.hub.port}: {exc.strerror}") from None
        with server:
            print(f"wmr-drive sim: socketcand hub on {sim.hub.host}:{server.port}, channel {sim.hub.channel}; "
                  f"connect with bus {{interface: socketcand, host: {sim.hub.host}, port: {server.port}, "
                  f"channel: {sim.hub.channel}}}", flush=True)
            with fix_publishing(publish_fixes, server.robot.params.pose_fixes is not None, server.robot.take_fixes,
                                lambda: server.runner.clock_at_sim_zero_s):
                while not stop.wait(0.2):
                    pass
        return 0
