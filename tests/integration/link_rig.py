"""A lock-step rig for link and reboot faults: the full daemon stack against the simulated robot,
driven cycle by cycle, with the daemon's CAN bus behind a `sim_bus.can_adapter.FaultyAdapter`
and a third node on the channel that records every frame the daemon sends."""

from __future__ import annotations

import dataclasses
import struct
from collections.abc import Callable
from concurrent.futures import Future
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import can

from sim_bus.can_adapter import FaultyAdapter
from wmr_drive.backends import backend_for
from wmr_drive.backends.can_family import VirtualCanLink
from wmr_drive.cli.app import Daemon, LockstepClock
from wmr_drive.config import Config, load
from wmr_drive.core.state_machine import Reset, StartTrajectory

REPO = Path(__file__).resolve().parents[2]
DIAGONAL = {"kind": "line", "start": [0, 0], "end": [10, 10], "speed": 0.1}
ODRIVE_SET_INPUT_VEL = 0x0D


def config(name: str = "sim", *overrides: str) -> Config:
    return load(REPO / "config" / f"{name}.yaml", list(overrides))


class Rig:
    """The daemon (ControlCore, drivers, CanPort) and the SimRobot in lock-step at 100 Hz."""

    def __init__(self, cfg: Config, *, faulty_can: bool = True) -> None:
        self.cfg = cfg
        self.clock = LockstepClock()
        self._stack = ExitStack()
        backend = backend_for(cfg)
        sim = self._stack.enter_context(backend.lockstep_sim())
        self.robot: Any = sim.robot
        link = sim.link
        self.adapter: FaultyAdapter | None = None
        self.watch: can.BusABC | None = None
        if faulty_can and isinstance(link, VirtualCanLink):
            self.adapter = FaultyAdapter(link.channel, clock=self.clock)
            link = dataclasses.replace(link, open_bus=self.adapter.open)
            self.watch = can.Bus(interface="virtual", channel=link.channel)
            self._stack.callback(self.watch.shutdown)
        self.daemon = Daemon(cfg, sim_link=link, clock=self.clock)
        self._stack.callback(self.daemon.close)
        self.core = self.daemon.core
        self.k = 0
        self.log: list[tuple[float, str, str | None]] = []  # (t_s, state, fault) after every cycle
        self.sent: list[tuple[float, int, bytes]] = []  # (t_s, id, data) the daemon sent, seen by the watcher

    @property
    def t_s(self) -> float:
        return round(self.k * 0.01, 6)

    def close(self) -> None:
        self._stack.close()

    def __enter__(self) -> Rig:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def cycle(self) -> None:
        self.k += 1
        t = self.t_s
        self.clock.t_s = t
        self.robot.advance_to(t)
        self.core.cycle(t)
        self.log.append((t, self.core.state, self.core.fault))
        if self.watch is not None:
            while (msg := self.watch.recv(0)) is not None:
                self.sent.append((t, msg.arbitration_id, bytes(msg.data)))

    def run_until(self, t_s: float, until: Callable[[], bool] | None = None) -> bool:
        """Cycle up to t_s [s] or until `until()` holds (checked after each cycle); whether it held."""
        while self.t_s < t_s - 1e-9:
            self.cycle()
            if until is not None and until():
                return True
        return until is None

    def submit(self, command: Any) -> Future[dict[str, Any]]:
        return self.core.submit(command)

    def track(self, spec: dict[str, Any] = DIAGONAL) -> Future[dict[str, Any]]:
        return self.submit(StartTrajectory(self.core.validate_trajectory(spec)))

    def reset(self, timeout_s: float = 1.5) -> dict[str, Any]:
        """Send reset and cycle until it is answered; its reply (raises CommandError if refused)."""
        fut = self.submit(Reset())
        self.run_until(self.t_s + timeout_s, fut.done)
        return fut.result(0)

    def state_at(self, t_s: float) -> str:
        return next(s for t, s, _ in self.log if t >= t_s - 1e-9)

    def link(self) -> Any:
        return self.core.ports[0].link_status()


def odrive_speeds(sent: list[tuple[float, int, bytes]], since_s: float, until_s: float = 1e9) -> list[float]:
    """Set_Input_Vel values [motor rev/s] the daemon sent in [since_s, until_s)."""
    return [struct.unpack_from("<f", data)[0] for t, can_id, data in sent
            if since_s <= t < until_s and can_id & 0x1F == ODRIVE_SET_INPUT_VEL]
