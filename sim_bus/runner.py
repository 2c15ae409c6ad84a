"""Run the simulated robot in real time until stopped.

`RealtimeSim` paces a SimRobot against the host's monotonic clock in a thread: every ~1 ms
(or sooner when a frame falls due) it calls robot.advance_to(t0_sim + elapsed wall time), so
received frames are applied within about a millisecond and cyclic frames go out on time.

`SimServer` bundles what a separate process needs: a SimRobot on a private virtual channel,
the socketcand hub in front of it and the real-time runner. `python -m sim_bus.runner
--port 29536` serves the default robot until SIGINT/SIGTERM (the daemon's own CLI maps its
config onto SimParams and uses SimServer the same way).
"""

from __future__ import annotations

import argparse
import logging
import signal
import threading
import uuid
from types import FrameType

import can

from sim_bus.clock import Clock, MonotonicClock
from sim_bus.hub import Hub
from sim_bus.robot import SimParams, SimRobot

log = logging.getLogger(__name__)


class RealtimeSim:
    """Advances a SimRobot in real time on its own thread; start()/stop()."""

    def __init__(self, robot: SimRobot, *, granularity_s: float = 0.001, clock: Clock | None = None) -> None:
        if not granularity_s > 0.0:
            raise ValueError("granularity_s must be > 0")
        self.robot = robot
        self.granularity_s = granularity_s
        self.clock = clock if clock is not None else MonotonicClock()
        self.error: BaseException | None = None  # what ended the thread, if it failed
        # clock.now() at simulated t = 0 once running (None before): maps the robot's stamps
        # (pose fixes) onto the clock; the host's monotonic clock with the default clock.
        self.clock_at_sim_zero_s: float | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self) -> RealtimeSim:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> RealtimeSim:
        if self._thread is not None:
            raise RuntimeError("RealtimeSim already started")
        self._thread = threading.Thread(target=self._run, name="sim-realtime", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop the thread and wait for it (the robot keeps its state; the bus stays open)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)

    def _run(self) -> None:
        robot, clock = self.robot, self.clock
        wall0 = clock.now()
        sim0 = robot.t_s
        self.clock_at_sim_zero_s = wall0 - sim0
        try:
            while not self._stop.is_set():
                target = sim0 + (clock.now() - wall0)
                robot.advance_to(target)
                wait = min(self.granularity_s, robot.next_event_s() - target)
                if wait > 0.0:
                    self._stop.wait(wait)
        except BaseException as exc:  # record it for the owner; the thread must not die silently
            self.error = exc
            log.exception("real-time simulation stopped")


class SimServer:
    """SimRobot + Hub + RealtimeSim: the simulated robot as a socketcand service."""

    def __init__(
        self,
        params: SimParams,
        host: str = "127.0.0.1",
        port: int = 0,
        *,
        bus_name: str | None = "can0",
        channel: str | None = None,
    ) -> None:
        self.channel = channel if channel is not None else f"wmr-sim-{uuid.uuid4().hex}"
        self.bus = can.Bus(interface="virtual", channel=self.channel)
        self.robot = SimRobot(params, self.bus)
        try:
            self.hub = Hub(self.channel, host, port, bus_name=bus_name, faults=self.robot.faults)
        except OSError:
            self.bus.shutdown()
            raise
        self.runner = RealtimeSim(self.robot)

    @property
    def port(self) -> int:
        """The hub's bound TCP port."""
        return int(self.hub.port)

    @property
    def address(self) -> tuple[str, int]:
        return self.hub.address

    def __enter__(self) -> SimServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def start(self) -> SimServer:
        self.hub.start()
        self.runner.start()
        return self

    def close(self) -> None:
        self.runner.stop()
        self.hub.close()
        self.bus.shutdown()


def main(argv: list[str] | None = None) -> int:
    """Serve the default simulated robot over the socketcand hub until SIGINT/SIGTERM."""
    ap = argparse.ArgumentParser(prog="python -m sim_bus.runner", description=__doc__.splitlines()[0])
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=29536)
    ap.add_argument("--bus-name", default="can0", help="the CHANNEL clients open")
    ap.add_argument("--watchdog-timeout-s", type=float, default=0.5)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    with SimServer(SimParams(watchdog_timeout_s=args.watchdog_timeout_s), args.host, args.port,
                   bus_name=args.bus_name) as server:
        log.info("simulated robot on socketcand hub %s:%d (channel %s)", args.host, server.port, args.bus_name)
        while not stop.wait(0.5):
            if not server.runner.running:
                log.error("the simulation thread stopped: %s", server.runner.error)
                return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
