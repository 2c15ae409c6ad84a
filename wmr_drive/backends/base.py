"""The backend seam: what the composition root (cli/app.py) asks of a drive family, and what it gets back."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, TypeVar, runtime_checkable

from wmr_drive.config.base import ConfigError, DriveSection, WheelName

if TYPE_CHECKING:  # wmr_drive.config imports this package: only type names from it and from drivers
    from drivers.base import Port, WheelDrive
    from wmr_drive.config import Config, SimConfig

WHEELS: tuple[WheelName, WheelName] = ("right", "left")


@dataclass(frozen=True)
class SimLink:
    """How the drives reach a simulated robot in place of the configured bus or ports.

    Each backend defines its own kinds (a virtual CAN channel, an in-process serial handler, a
    pty path) and accepts only those in build_hardware.
    """


@dataclass
class Hardware:
    """The drives of both wheels, the links they share, and what closes them."""

    right: WheelDrive
    left: WheelDrive
    ports: list[Port]
    closers: list[Callable[[], None]] = field(default_factory=list)

    def close(self) -> None:
        for close in reversed(self.closers):
            close()


class LockstepRobot(Protocol):
    """What `simulate` needs of a simulated robot advanced in lock-step with the control loop."""

    @property
    def truth_pose(self) -> tuple[float, float, float]:
        """The robot's true pose (x_m, y_m, theta_rad), which odometry only estimates."""
        ...

    def advance_to(self, t_s: float) -> None:
        """Run the simulation up to simulated time t_s [s]: the drives send what is due until then."""
        ...


@dataclass(frozen=True)
class LockstepSim:
    """A simulated robot for `simulate`, and the link build_hardware uses to reach it."""

    robot: LockstepRobot
    link: SimLink


# `wmr-drive sim`'s fix publisher: entered with a take_fixes (as EmbeddedSim.take_fixes) while serving.
FixPublishing = Callable[[Callable[[], list[Any]]], AbstractContextManager[object]]


@dataclass(frozen=True)
class EmbeddedSim:
    """A simulated robot running in real time in the daemon's own process.

    link: what build_hardware needs to reach it (None: the configured bus already does);
    step: if set, the control thread calls step(now_s) right before each read, so the simulated
    drives have sent everything due up to now [s, monotonic] even when the whole process was
    descheduled; take_fixes: the simulated pose reference's fixes, for a publisher.
    """

    link: SimLink | None = None
    step: Callable[[float], None] | None = None
    # sim.pose_fixes: () -> the simulated fixes (sim_bus.pose_fixes.SimFix) arrived by now, their
    # stamps on the monotonic clock; thread-safe. None: the simulator has no fix source.
    take_fixes: Callable[[], list[Any]] | None = None


@runtime_checkable
class Backend(Protocol):
    """One drive family, built from the validated config; the only code that maps its sections.

    Everything it hands on (to drivers, simulator, core) is plain values. Errors the user can
    fix are ConfigError naming the key.
    """

    def __init__(self, cfg: Config) -> None:
        """Take the config; ConfigError when its drives are not this backend's type."""
        ...

    def build_hardware(self, *, sim_link: SimLink | None = None, can_log: str | None = None,
                       clock: Callable[[], float] = time.monotonic) -> Hardware:
        """Open the links (the configured ones, or `sim_link`) and both wheels' drives.

        can_log: a CAN frame log file to record into (ignored, with a warning, without CAN);
        clock: the drives' time source [s].
        """
        ...

    def lockstep_sim(self, channel: str | None = None) -> AbstractContextManager[LockstepSim]:
        """The simulated robot for `simulate`, open for the duration of the `with` block.

        channel: the in-process virtual CAN channel's name (CAN backends; default: a unique one).
        """
        ...

    def embedded_sim(self) -> AbstractContextManager[EmbeddedSim | None]:
        """For `run`: the simulated robot running in this process, or None when the config asks for none."""
        ...

    def serve_sim(self, stop: threading.Event, publish_fixes: FixPublishing | None = None) -> int:
        """`wmr-drive sim`: serve the simulated robot to other processes until `stop`; the exit code.

        publish_fixes: with sim.pose_fixes, entered with the fixes' take() (stamps on the monotonic
        clock) for as long as the simulator serves: it publishes them where the daemon listens.
        """
        ...


D = TypeVar("D", bound=DriveSection)


def drive_of(cfg: Config, wheel: WheelName) -> DriveSection:
    """The `drives.<wheel>` section."""
    return cfg.drives.right if wheel == "right" else cfg.drives.left


def own_drives(cfg: Config, schema: type[D]) -> dict[WheelName, D]:
    """Both wheels' drive sections, checked to be of this backend's `schema`."""
    drives: dict[WheelName, D] = {}
    for wheel in WHEELS:
        d = drive_of(cfg, wheel)
        if not isinstance(d, schema):
            raise ConfigError(f"drives.{wheel}.type: expected {schema.__struct_config__.tag}")
        drives[wheel] = d
    return drives


def sim_of(cfg: Config, what: str = "this command") -> SimConfig:
    """The `sim` section; ConfigError naming `what` needs it when there is none."""
    if cfg.sim is None:
        raise ConfigError(f"sim: {what} needs a `sim` section")
    return cfg.sim
