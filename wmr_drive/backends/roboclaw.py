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
from dataclasses import dataclass
from typing import TYPE_CHECKING

from drivers.base import WheelDrive
from drivers.roboclaw import RoboclawMotor, RoboclawPort
from drivers.roboclaw.transport import InProcessTransport, SerialTransport
from wmr_drive.backends.base import (
    Backend,
    EmbeddedSim,
    FixPublishing,
    Hardware,
    LockstepSim,
    SimLink,
    own_drives,
    sim_of,
)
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
from wmr_drive.config.drives.roboclaw import RoboclawDriveConfig

if TYPE_CHECKING:
    from sim_bus.roboclaw import PtyRoboclawServer, RoboclawSimParams

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class InProcessSerialLink(SimLink):
    """The lock-step emulated controllers, answering each request synchronously in this thread.

    handle(request) -> reply bytes; reply_delay_s() -> extra reply latency now [s];
    port_open() -> False while the port has vanished (an unplugged adapter).
    """

    handle: Callable[[bytes], bytes]
    reply_delay_s: Callable[[], float]
    port_open: Callable[[], bool]


@dataclass(frozen=True)
class PtyLink(SimLink):
    """A simulator's pseudo-terminal link path, opened in place of every `drives.*.port`."""

    path: str


def sim_params_from(cfg: Config) -> RoboclawSimParams:
    """The RoboClaw simulator's plain parameters from the `sim` and `drives` sections.

    `sim.wiring` says which channel turns which wheel (a swap names the other channel), which
    way and with which gear. The emulated encoders count sim.encoder_counts_per_rev per motor turn when it is set (a
    mis-configured drives.*.counts_per_rev then shows as a scale error, as on a real robot),
    else drives.*.counts_per_rev: a RoboClaw always reports whole counts.
    """
    from sim_bus.roboclaw import ChannelMount, RoboclawSimParams

    sim = sim_of(cfg)
    drives = own_drives(cfg, RoboclawDriveConfig)
    truth = sim_wiring(cfg, sim)  # which channel turns which wheel, which way, with which gear
    mounts = {}
    wheels = {}
    for wheel in drives:
        t, d = truth[wheel], drives[truth[wheel].drive]
        mounts[wheel] = ChannelMount(address=int(t.key[0]), channel=str(t.key[1]), gear_ratio=t.gear_ratio,
                                     direction=t.direction,
                                     counts_per_rev=sim.encoder_counts_per_rev or d.counts_per_rev)
        # encoder counts 0 here: the emulated controller counts (whole counts) itself
        wheels[wheel] = sim_wheel_params(sim, wheel, t.gear_ratio, 0)
    if mounts["right"].address == mounts["left"].address and mounts["right"].channel == mounts["left"].channel:
        raise ConfigError("drives: right and left use the same address and channel")
    return RoboclawSimParams(
        right_wheel=wheels["right"],
        left_wheel=wheels["left"],
        track_half_width_m=sim_track_half_width_m(cfg, sim),
        start_pose=sim.start_pose,
        right=mounts["right"],
        left=mounts["left"],
        faults=sim_fault_params(sim),
        ground=sim_ground_params(sim),
        pose_fixes=sim_pose_fix_params(sim),
    )


class RoboclawBackend(Backend):
    """`type: roboclaw` drives; the simulator emulates the controllers byte for byte."""

    def __init__(self, cfg: Config) -> None:
        self._cfg = cfg
        self._drives: dict[WheelName, RoboclawDriveConfig] = own_drives(cfg, RoboclawDriveConfig)

    # ------------------------------------------------------------------------ real drives
    def build_hardware(self, *, sim_link: SimLink | None = None, can_log: str | None = None,
                       clock: Callable[[], float] = time.monotonic) -> Hardware:
        """Open the serial port(s) (or reach the simulator `sim_link`) and both motors.

        sim_link: an InProcessSerialLink (lock-step: in-process, synchronous), or a PtyLink (a
        pty that replaces every drives.*.port), or None (the configured ports).
        """
        if sim_link is not None and not isinstance(sim_link, InProcessSerialLink | PtyLink):
            raise TypeError(f"{type(self).__name__}: cannot reach the drives through {sim_link!r}")
        if can_log:
            log.warning("--can-log: serial drives have no CAN frames to record; ignored")
        period_s = 1.0 / self._cfg.control.rate_hz
        in_process = sim_link if isinstance(sim_link, InProcessSerialLink) else None
        ports: dict[str, RoboclawPort] = {}
        try:
            motors: list[WheelDrive] = []
            for wheel, d in self._drives.items():
                key = "" if in_process is not None else (sim_link.path if isinstance(sim_link, PtyLink) else d.port)
                port = ports.get(key)
                if port is None:
                    port = ports[key] = _open_port(wheel, d, key, in_process, period_s, clock)
                motors.append(RoboclawMotor(wheel, port, d.address, d.channel, d.counts_per_rev,
                                            gear_ratio=d.gear_ratio, direction=d.direction,
                                            serial_timeout_s=d.serial_timeout_s,
                                            expected_version=d.expect_version))
        except BaseException:
            for port in ports.values():
                port.close()
            raise
        port_list = list(ports.values())
        return Hardware(motors[0], motors[1], list(port_list), [p.close for p in port_list])

    # ------------------------------------------------------------------------ simulated robot
    @contextmanager
    def lockstep_sim(self, channel: str | None = None) -> Iterator[LockstepSim]:
        """A RoboclawSimRobot in this process, reached by an InProcessSerialLink (`channel` is not used)."""
        from sim_bus.roboclaw import RoboclawSimRobot

        robot = RoboclawSimRobot(sim_params_from(self._cfg))
        yield LockstepSim(robot=robot, link=InProcessSerialLink(
            handle=robot.handle, reply_delay_s=robot.reply_delay_s, port_open=lambda: bool(robot.port_open)))

    def _external_sim(self) -> bool:
        """Every drive's port is sim.pty_link: a `wmr-drive sim` process serves it."""
        sim = self._cfg.sim
        return sim is not None and sim.pty_link is not None and all(
            d.port == sim.pty_link for d in self._drives.values())

    def _serve(self, link_path: str) -> PtyRoboclawServer:
        from sim_bus.roboclaw import PtyRoboclawServer, RoboclawSimRobot

        server = PtyRoboclawServer(RoboclawSimRobot(sim_params_from(self._cfg)), link_path,
                                   baudrate=self._drives["right"].baudrate)
        try:
            return server.start()
        except OSError as exc:
            raise ConfigError(f"sim.pty_link: cannot link the simulator's pty at {link_path}: {exc}") from None

    @contextmanager
    def embedded_sim(self) -> Iterator[EmbeddedSim | None]:
        """With a `sim` section, serve the emulated RoboClaw on a pty in this process.

        Yields an EmbeddedSim whose link is a PtyLink to the pty's link path (sim.pty_link when
        set, else a private path), which build_hardware opens in place of drives.*.port; no
        `step`: the pty server answers the driver's I/O thread on its own thread, as a real
        controller would. None (no simulator) without a `sim` section or when an external
        `wmr-drive sim` serves.
        """
        if self._cfg.sim is None or self._external_sim():
            yield None
            return
        with tempfile.TemporaryDirectory(prefix="wmr-roboclaw-") as tmp:
            link = self._cfg.sim.pty_link or os.path.join(tmp, "roboclaw")
            server = self._serve(link)
            try:
                fixes = None if server.robot.params.pose_fixes is None else fixes_on_monotonic(
                    server.robot.take_fixes, lambda: server.monotonic_at_sim_zero_s)
                yield EmbeddedSim(link=PtyLink(link), take_fixes=fixes)
            finally:
                server.stop()
                _log_served(server)

    def serve_sim(self, stop: threading.Event, publish_fixes: FixPublishing | None = None) -> int:
        """`wmr-drive sim`: the emulated RoboClaw on a pty linked at sim.pty_link until `stop`."""
        sim = sim_of(self._cfg, "`wmr-drive sim`")
        link = sim.pty_link or os.path.join(tempfile.gettempdir(), f"wmr-roboclaw-{os.getpid()}")
        server = self._serve(link)
        try:
            print(f"wmr-drive sim: emulated RoboClaw on {server.pty_path}, linked at {link}; connect with "
                  f"drives.*.port: {link} (baudrate {self._drives['right'].baudrate})", flush=True)
            with fix_publishing(publish_fixes, server.robot.params.pose_fixes is not None, server.robot.take_fixes,
                                lambda: server.monotonic_at_sim_zero_s):
                while not stop.wait(0.2):
                    if server.error is not None:
                        log.error("roboclaw sim: server failed: %r", server.error)
                        return 1
        finally:
            server.stop()
            _log_served(server)
        return 0


def _open_port(wheel: WheelName, d: RoboclawDriveConfig, path: str, link: InProcessSerialLink | None,
               period_s: float, clock: Callable[[], float]) -> RoboclawPort:
    """A threaded port on the serial device `path`, or (link given) a synchronous in-process one."""
    if link is not None:
        transport = InProcessTransport(link.handle, d.baudrate, extra_latency_s=link.reply_delay_s,
                                       available=link.port_open)
        return RoboclawPort(transport, d.baudrate, period_s=period_s, threaded=False, clock=clock,
                            name="roboclaw-sim")
    try:
        serial_transport = SerialTransport(path, d.baudrate)
    except (OSError, ValueError) as exc:  # serial.SerialException is an OSError
        raise ConfigError(f"drives.{wheel}.port: cannot open {path} at {d.baudrate} baud: {exc}") from None
    return RoboclawPort(serial_transport, d.baudrate, period_s=period_s, threaded=True, clock=clock,
                        name=f"roboclaw {path}")


def _log_served(server: PtyRoboclawServer) -> None:
    robot = server.robot
    elapsed = (server.stopped_s or time.monotonic()) - server.started_s
    log.info("roboclaw sim: %d speed commands received in %.2f s of serving, %.1f Hz from the first to the last; "
             "counters %s", robot.speed_commands(), elapsed, robot.speed_command_rate_hz(), robot.counters())
