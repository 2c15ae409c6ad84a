"""CAN drive backends (ODrive CANSimple; CiA 402 plugs in beside it): one python-can bus, one CanPort.

Simulated: sim_bus's SimRobot on a python-can `virtual` channel (in-process), or behind the
socketcand hub (`wmr-drive sim`).
"""

from __future__ import annotations

import os
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from typing import Any

import can

from drivers.base import WheelDrive
from drivers.can_port import CanPort
from drivers.odrive import OdriveAxis
from wmr_drive.backends import EmbeddedSim, Hardware, sim_fault_params, sim_wheel_params
from wmr_drive.config import Cia402DriveConfig, Config, ConfigError, OdriveDriveConfig

WHEELS = ("right", "left")


# ---------------------------------------------------------------------------- real drives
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


def _build_odrive(name: str, d: Any, port: CanPort) -> WheelDrive:
    assert isinstance(d, OdriveDriveConfig)
    return OdriveAxis(name, port, d.node_id, gear_ratio=d.gear_ratio, direction=d.direction)


def _build_cia402(name: str, d: Any, port: CanPort) -> WheelDrive:
    from drivers.base import DriveError
    from drivers.cia402 import Cia402Drive

    assert isinstance(d, Cia402DriveConfig)
    try:
        return Cia402Drive(name, port, d.node_id, eds=d.eds, mode=d.mode, counts_per_rev=d.counts_per_rev,
                           gear_ratio=d.gear_ratio, direction=d.direction, heartbeat_ms=d.heartbeat_ms)
    except (DriveError, ValueError) as exc:
        raise ConfigError(f"drives.{name}: {exc}") from None


# drive type -> builder(name, drive config, port).
DRIVE_BUILDERS: dict[str, Callable[[str, Any, CanPort], WheelDrive]] = {
    "odrive": _build_odrive,
    "cia402": _build_cia402,
}


def build_hardware(
    cfg: Config, *, sim_link: Any | None = None, can_log: str | None = None,
    clock: Callable[[], float] = time.monotonic,
) -> Hardware:
    """Open the bus (the config's, or the lock-step virtual channel `sim_link`) and both drives."""
    if sim_link is not None:
        from sim_bus.virtual_fast import open_virtual

        bus = open_virtual(sim_link)  # lock-step: python-can's virtual bus, cheaper copies
    else:
        bus = open_bus(cfg.bus)
    port = CanPort(bus, frame_logger=open_frame_logger(can_log))
    try:
        drives = []
        for name in WHEELS:
            d = getattr(cfg.drives, name)
            kind = type(d).__struct_config__.tag
            drives.append(DRIVE_BUILDERS[str(kind)](name, d, port))
    except BaseException:
        port.close()
        raise
    return Hardware(drives[0], drives[1], [port], [port.close])


# ---------------------------------------------------------------------------- simulated robot
def sim_params_from(cfg: Config) -> Any:
    """The simulator's plain parameters from the `sim` and `drives` sections."""
    from sim_bus.odrive import AxisMount
    from sim_bus.robot import SimParams

    sim = cfg.sim
    if sim is None:
        raise ConfigError("sim: this command needs a `sim` section")
    mounts: dict[str, Any] = {}
    wheels = {}
    for name in WHEELS:
        d = getattr(cfg.drives, name)
        if isinstance(d, Cia402DriveConfig):
            from drivers.cia402 import DEFAULT_EDS_PATH
            from sim_bus.cia402 import Cia402Mount

            mounts[name] = Cia402Mount(node_id=d.node_id, eds_path=str(d.eds or DEFAULT_EDS_PATH),
                                       gear_ratio=d.gear_ratio, direction=d.direction,
                                       counts_per_rev=d.counts_per_rev)
        else:
            mounts[name] = AxisMount(node_id=d.node_id, gear_ratio=d.gear_ratio, direction=d.direction)
        wheels[name] = sim_wheel_params(cfg, name, d.gear_ratio, sim.encoder_counts_per_rev)
    faults = sim_fault_params(cfg)
    return SimParams(
        right_wheel=wheels["right"],
        left_wheel=wheels["left"],
        track_half_width_m=cfg.robot.track_half_width_m,
        start_pose=sim.start_pose,
        right_axis=mounts["right"],
        left_axis=mounts["left"],
        heartbeat_period_s=sim.heartbeat_period_s,
        encoder_period_s=sim.encoder_period_s,
        watchdog_timeout_s=sim.watchdog_timeout_s,
        faults=faults,
    )


@contextmanager
def lockstep_sim(cfg: Config, channel: str | None = None) -> Iterator[Any]:
    """A SimRobot on a fresh in-process virtual channel; its `link` is that channel's name."""
    from sim_bus.robot import SimRobot
    from sim_bus.virtual_fast import open_virtual

    # Ends in "can1": CAN log writers read a trailing number as the channel (a uuid digit run
    # would overflow BLF's 16-bit channel field).
    channel = channel or f"wmr-simulate-{os.getpid()}-{uuid.uuid4().hex[:8]}-can1"
    bus = open_virtual(channel)
    try:
        robot = SimRobot(sim_params_from(cfg), bus)
        robot.link = channel  # type: ignore[attr-defined]
        yield robot
    finally:
        bus.shutdown()


@contextmanager
def embedded_sim(cfg: Config) -> Iterator[EmbeddedSim | None]:
    """With a `sim` section and a virtual bus, the simulated robot runs in this process.

    It is advanced by the control thread right before each read (EmbeddedSim.step), on the
    monotonic clock: no simulator thread competes for the GIL, and a process that was not
    scheduled for a while still finds the feedback the drives sent meanwhile, as with real drives.
    """
    if cfg.sim is None or cfg.bus.get("interface") != "virtual":
        yield None
        return
    from sim_bus.robot import SimRobot

    bus = can.Bus(interface="virtual", channel=cfg.bus.get("channel", "wmr"))
    try:
        robot = SimRobot(sim_params_from(cfg), bus)
        t0_s = time.monotonic()

        def step(now_s: float) -> None:
            robot.advance_to(max(0.0, now_s - t0_s))

        yield EmbeddedSim(link=None, step=step)  # the daemon opens its own bus on the same channel
    finally:
        bus.shutdown()


def serve_sim(cfg: Config, stop: threading.Event) -> int:
    """`wmr-drive sim`: the simulated robot in real time behind a socketcand hub."""
    from sim_bus.runner import SimServer

    sim = cfg.sim
    if sim is None:
        raise ConfigError("sim: `wmr-drive sim` needs a `sim` section")
    try:
        server = SimServer(sim_params_from(cfg), sim.hub.host, sim.hub.port, bus_name=sim.hub.channel)
    except OSError as exc:
        raise ConfigError(f"sim.hub: cannot listen on {sim.hub.host}:{sim.hub.port}: {exc.strerror}") from None
    with server:
        print(f"wmr-drive sim: socketcand hub on {sim.hub.host}:{server.port}, channel {sim.hub.channel}; "
              f"connect with bus {{interface: socketcand, host: {sim.hub.host}, port: {server.port}, "
              f"channel: {sim.hub.channel}}}", flush=True)
        while not stop.wait(0.2):
            pass
    return 0
