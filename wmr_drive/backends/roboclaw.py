"""RoboClaw backend (packet serial over pyserial): the drives on their serial ports, and the simulator.

Real: one `RoboclawPort` (one serial connection, its own I/O thread) per distinct
`drives.*.port`; wheels on one port share it.
Lock-step (`simulate`): the emulated controllers in this process, reached synchronously through
an in-process transport (same driver code, same bytes, same CRC; no pty, no thread).
Real time (`run` with a `sim` section): the emulated controllers served on a pseudo-terminal in
this process; the daemon opens the pty's link like a real port. When every `drives.*.port`
equals `sim.pty_link`, `run` does not embed a simulator: it connects to the one `wmr-drive sim`
serves at that path.
"""

from __future__ import annotations

import logging
import os
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from drivers.base import WheelDrive
from drivers.roboclaw import RoboclawMotor, RoboclawPort
from drivers.roboclaw.transport import InProcessTransport, SerialTransport
from wmr_drive.backends import EmbeddedSim, Hardware, sim_fault_params, sim_wheel_params
from wmr_drive.config import Config, ConfigError, RoboclawDriveConfig

log = logging.getLogger(__name__)

WHEELS = ("right", "left")


def _drive(cfg: Config, name: str) -> RoboclawDriveConfig:
    d = getattr(cfg.drives, name)
    if not isinstance(d, RoboclawDriveConfig):
        raise ConfigError(f"drives.{name}.type: expected roboclaw")
    return d


# ---------------------------------------------------------------------------- real drives
def _open_port(name: str, d: RoboclawDriveConfig, path: str, robot: Any, period_s: float,
               clock: Callable[[], float]) -> RoboclawPort:
    """A threaded port on the serial device `path`, or (robot given) a synchronous in-process one."""
    if robot is not None:
        transport = InProcessTransport(robot.handle, d.baudrate, extra_latency_s=robot.reply_delay_s,
                                       available=lambda: bool(robot.port_open))
        return RoboclawPort(transport, d.baudrate, period_s=period_s, threaded=False, clock=clock,
                            name="roboclaw-sim")
    try:
        serial_transport = SerialTransport(path, d.baudrate)
    except (OSError, ValueError) as exc:  # serial.SerialException is an OSError
        raise ConfigError(f"drives.{name}.port: cannot open {path} at {d.baudrate} baud: {exc}") from None
    return RoboclawPort(serial_transport, d.baudrate, period_s=period_s, threaded=True, clock=clock,
                        name=f"roboclaw {path}")


def build_hardware(
    cfg: Config, *, sim_link: Any | None = None, can_log: str | None = None,
    clock: Callable[[], float] = time.monotonic,
) -> Hardware:
    """Open the serial port(s) (or reach the lock-step robot `sim_link`) and both motors.

    sim_link: a RoboclawSimRobot (lock-step: in-process, synchronous), or a path (a pty link
    that replaces every drives.*.port), or None (the configured ports).
    """
    if can_log:
        log.warning("--can-log: serial drives have no CAN frames to record; ignored")
    period_s = 1.0 / cfg.control.rate_hz
    drives = {name: _drive(cfg, name) for name in WHEELS}
    in_process: Any = sim_link if sim_link is not None and not isinstance(sim_link, str) else None
    ports: dict[str, RoboclawPort] = {}
    try:
        motors: list[WheelDrive] = []
        for name, d in drives.items():
            key = "" if in_process is not None else (sim_link or d.port)
            port = ports.get(key)
            if port is None:
                port = ports[key] = _open_port(name, d, key, in_process, period_s, clock)
            motors.append(RoboclawMotor(name, port, d.address, d.channel, d.counts_per_rev,
                                        gear_ratio=d.gear_ratio, direction=d.direction,
                                        serial_timeout_s=d.serial_timeout_s, expected_version=d.expect_version))
    except BaseException:
        for port in ports.values():
            port.close()
        raise
    port_list = list(ports.values())
    return Hardware(motors[0], motors[1], list(port_list), [p.close for p in port_list])


# ---------------------------------------------------------------------------- simulated robot
def sim_params_from(cfg: Config) -> Any:
    """The RoboClaw simulator's plain parameters from the `sim` and `drives` sections.

    The emulated encoders count sim.encoder_counts_per_rev per motor turn when it is set (a
    mis-configured drives.*.counts_per_rev then shows as a scale error, as on a real robot),
    else drives.*.counts_per_rev: a RoboClaw always reports whole counts.
    """
    from sim_bus.roboclaw_sim import ChannelMount, RoboclawSimParams

    sim = cfg.sim
    if sim is None:
        raise ConfigError("sim: this command needs a `sim` section")
    drives = {name: _drive(cfg, name) for name in WHEELS}
    mounts = {}
    wheels = {}
    for name, d in drives.items():
        mounts[name] = ChannelMount(address=d.address, channel=d.channel, gear_ratio=d.gear_ratio,
                                    direction=d.direction,
                                    counts_per_rev=sim.encoder_counts_per_rev or d.counts_per_rev)
        # encoder counts 0 here: the emulated controller counts (whole counts) itself
        wheels[name] = sim_wheel_params(cfg, name, d.gear_ratio, 0)
    if mounts["right"].address == mounts["left"].address and mounts["right"].channel == mounts["left"].channel:
        raise ConfigError("drives: right and left use the same address and channel")
    faults = sim_fault_params(cfg)
    return RoboclawSimParams(
        right_wheel=wheels["right"],
        left_wheel=wheels["left"],
        track_half_width_m=cfg.robot.track_half_width_m,
        start_pose=sim.start_pose,
        right=mounts["right"],
        left=mounts["left"],
        faults=faults,
    )


@contextmanager
def lockstep_sim(cfg: Config, channel: str | None = None) -> Iterator[Any]:
    """A RoboclawSimRobot in this process; its `link` is the robot itself (`channel` is not used)."""
    from sim_bus.roboclaw_sim import RoboclawSimRobot

    yield RoboclawSimRobot(sim_params_from(cfg))


def _external_sim(cfg: Config) -> bool:
    """Every drive's port is sim.pty_link: a `wmr-drive sim` process serves it."""
    sim = cfg.sim
    return sim is not None and sim.pty_link is not None and all(
        _drive(cfg, name).port == sim.pty_link for name in WHEELS)


def _serve(cfg: Config, link_path: str) -> Any:
    from sim_bus.roboclaw_sim import PtyRoboclawServer, RoboclawSimRobot

    server = PtyRoboclawServer(RoboclawSimRobot(sim_params_from(cfg)), link_path,
                               baudrate=_drive(cfg, "right").baudrate)
    try:
        return server.start()
    except OSError as exc:
        raise ConfigError(f"sim.pty_link: cannot link the simulator's pty at {link_path}: {exc}") from None


def _log_served(server: Any) -> None:
    robot = server.robot
    elapsed = (server.stopped_s or time.monotonic()) - server.started_s
    log.info("roboclaw sim: %d speed commands received in %.2f s of serving, %.1f Hz from the first to the last; "
             "counters %s", robot.speed_commands(), elapsed, robot.speed_command_rate_hz(), robot.counters())


@contextmanager
def embedded_sim(cfg: Config) -> Iterator[EmbeddedSim | None]:
    """With a `sim` section, serve the emulated RoboClaw on a pty in this process.

    Yields an EmbeddedSim whose link is the pty's link path (sim.pty_link when set, else a
    private path), which build_hardware opens in place of drives.*.port; no `step`: the pty
    server answers the driver's I/O thread on its own thread, as a real controller would.
    None (no simulator) without a `sim` section or when an external `wmr-drive sim` serves.
    """
    if cfg.sim is None or _external_sim(cfg):
        yield None
        return
    with tempfile.TemporaryDirectory(prefix="wmr-roboclaw-") as tmp:
        link = cfg.sim.pty_link or os.path.join(tmp, "roboclaw")
        server = _serve(cfg, link)
        try:
            yield EmbeddedSim(link=link)
        finally:
            server.stop()
            _log_served(server)


def serve_sim(cfg: Config, stop: threading.Event) -> int:
    """`wmr-drive sim`: the emulated RoboClaw on a pty linked at sim.pty_link until `stop`."""
    sim = cfg.sim
    if sim is None:
        raise ConfigError("sim: `wmr-drive sim` needs a `sim` section")
    link = sim.pty_link or os.path.join(tempfile.gettempdir(), f"wmr-roboclaw-{os.getpid()}")
    server = _serve(cfg, link)
    try:
        print(f"wmr-drive sim: emulated RoboClaw on {server.pty_path}, linked at {link}; connect with "
              f"drives.*.port: {link} (baudrate {_drive(cfg, 'right').baudrate})", flush=True)
        while not stop.wait(0.2):
            if server.error is not None:
                log.error("roboclaw sim: server failed: %r", server.error)
                return 1
    finally:
        server.stop()
        _log_served(server)
    return 0
