"""The simulated pose reference (sim.pose_fixes) into the daemon, by the path a real source takes.

Lock-step (`simulate`, calibration and benchmark sessions): after the robot has advanced to t,
the fixes that have arrived by t are handed to `ControlCore.submit_fix` (the control thread's
fix queue), before the cycle at t: the same queue the Zenoh subscriber fills in `run`. The
loop's clock is simulated time, so the stamp is the source's capture stamp as it is (including
its clock offset). With `localization.source_clock: unsynchronised` the fix also carries its
arrival instant (the simulated network's, on the same simulated clock), as the Zenoh ingestion
stamps a real fix's arrival, and the core's localizer estimates the offset from the two.

Real time (`run` with the embedded simulator): `FixPublisher` publishes each arrived fix as JSON
on `<prefix>/fix` over Zenoh, the key and format of a real source (x_m, y_m, theta_rad,
t_capture_s as UNIX time, std_xy_m, std_theta_rad, source), where the daemon's own subscriber
receives it. `wmr-drive sim` (the simulator in its own process) does the same from a Zenoh peer
of its own that connects to where the daemon of the same config listens (`zenoh_fix_publishing`).
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, ExitStack, contextmanager
from typing import Any, Protocol

from wmr_drive.config import Config, ConfigError
from wmr_drive.core.localization import PoseFix
from wmr_drive.runtime.control import ControlCore

log = logging.getLogger(__name__)


class SimFixLike(Protocol):
    """What sim_bus.pose_fixes.SimFix carries (the simulator is not imported here)."""

    x_m: float
    y_m: float
    theta_rad: float | None
    t_capture_s: float
    std_xy_m: float
    std_theta_rad: float | None
    source: str
    t_release_s: float  # when it arrives [s, the same clock as t_capture_s without the source's offset]


class FixRobot(Protocol):
    def take_fixes(self) -> list[Any]:
        """The simulated fixes that have arrived by the robot's time (sim_bus SimFix)."""
        ...


def to_pose_fix(fix: SimFixLike, t_capture_s: float, t_arrival_s: float | None = None) -> PoseFix:
    """The estimator's PoseFix for a simulated fix captured at t_capture_s [s, the control loop's clock;
    the source's with t_arrival_s, its arrival on the loop clock, for an unsynchronised source]."""
    return PoseFix(x_m=fix.x_m, y_m=fix.y_m, theta_rad=fix.theta_rad, t_capture_s=t_capture_s,
                   std_xy_m=fix.std_xy_m, std_theta_rad=fix.std_theta_rad, source=fix.source,
                   t_arrival_s=t_arrival_s)


class LockstepFixFeed:
    """Hands the robot's arrived fixes to the core's fix queue (lock-step: call before each cycle).

    A robot without take_fixes (or without a fix source) delivers nothing; with localization off
    the state machine ignores the fixes, as it ignores a real source's.
    """

    def __init__(self, robot: object, core: ControlCore) -> None:
        take = getattr(robot, "take_fixes", None)
        if getattr(robot, "has_fix_source", True) is False:
            take = None  # it would answer [] every cycle (under its lock)
        self._take: Callable[[], list[Any]] | None = take if callable(take) else None
        self._core = core
        loc = core.params.localization
        self._unsynchronised = loc is not None and loc.source_clock == "unsynchronised"
        self.delivered = 0

    def deliver(self) -> int:
        """Submit every fix that has arrived by now; returns how many."""
        if self._take is None:
            return 0
        fixes = self._take()
        for fix in fixes:
            arrival = fix.t_release_s if self._unsynchronised else None
            self._core.submit_fix(to_pose_fix(fix, fix.t_capture_s, arrival))
        self.delivered += len(fixes)
        return len(fixes)


def fix_json(fix: SimFixLike, t_capture_unix_s: float) -> bytes:
    """The `<prefix>/fix` message of a real source for one simulated fix."""
    body: dict[str, Any] = {"x_m": fix.x_m, "y_m": fix.y_m, "t_capture_s": t_capture_unix_s,
                            "std_xy_m": fix.std_xy_m, "source": fix.source}
    if fix.theta_rad is not None:
        body["theta_rad"] = fix.theta_rad
        if fix.std_theta_rad is not None:
            body["std_theta_rad"] = fix.std_theta_rad
    return json.dumps(body, allow_nan=False).encode()


class FixPublisher:
    """A thread that publishes the embedded simulator's fixes on `key` as a real source would.

    take_fixes() -> fixes whose stamps are on the monotonic clock (the backend maps the simulator's
    time); they are stamped in UNIX time for the wire. Polls every poll_s [s]: the poll adds at
    most that much transport latency, as a network would (the stamps are capture stamps).
    """

    def __init__(self, session: Any, key: str, take_fixes: Callable[[], list[Any]], *, poll_s: float = 0.005) -> None:
        import zenoh

        self._publisher = session.declare_publisher(key, encoding=zenoh.Encoding.APPLICATION_JSON)
        self._take = take_fixes
        self._poll_s = poll_s
        self._unix_minus_monotonic_s = time.time() - time.monotonic()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="wmr-sim-fixes", daemon=True)
        self.published = 0

    def start(self) -> FixPublisher:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(1.0)
        self._publisher.undeclare()

    def _run(self) -> None:
        while not self._stop.wait(self._poll_s):
            for fix in self._take():
                self._publisher.put(fix_json(fix, fix.t_capture_s + self._unix_minus_monotonic_s))
                self.published += 1


def start_fix_publisher(session: Any, prefix: str, take_fixes: Callable[[], list[Any]] | None,
                        stack: ExitStack) -> None:
    """`run`: publish the embedded simulator's fixes on `<prefix>/fix` (nothing without a fix source)."""
    if take_fixes is None:
        return
    publisher = FixPublisher(session, f"{prefix}/fix", take_fixes).start()
    stack.callback(publisher.stop)
    log.info("simulated pose fixes (sim.pose_fixes) published on %s/fix", prefix)


def sim_peer_overrides(listen_endpoints: Any) -> dict[str, Any]:
    """Zenoh settings for `wmr-drive sim`'s own session: a peer that connects to where the daemon
    listens (its `listen/endpoints`), listens nowhere itself, no multicast scouting. A peer keeps
    retrying its connect endpoints, so the simulator may start before the daemon."""
    if not (isinstance(listen_endpoints, list) and listen_endpoints
            and all(isinstance(e, str) for e in listen_endpoints)):
        raise ConfigError("telemetry.zenoh: listen/endpoints: `wmr-drive sim` publishes sim.pose_fixes to the "
                          f"daemon's listen endpoints and needs a list of them, got {listen_endpoints!r}")
    return {"mode": "peer", "connect/endpoints": list(listen_endpoints), "listen/endpoints": [],
            "scouting/multicast/enabled": False}


def zenoh_fix_publishing(cfg: Config) -> Callable[[Callable[[], list[Any]]], AbstractContextManager[object]] | None:
    """`wmr-drive sim`: a publisher of the simulated fixes on `<prefix>/fix` toward the daemon of the
    same config (None when there is nothing to publish or telemetry is off)."""
    if cfg.sim is None or cfg.sim.pose_fixes is None:
        return None
    t = cfg.telemetry
    if not t.enabled:
        log.warning("sim.pose_fixes: telemetry is off, so `wmr-drive sim` publishes no fixes")
        return None
    from wmr_drive.telemetry.session import ZenohConfigError, close_session, load_config, open_session

    try:
        raw = load_config(None if t.zenoh_config_file else t.zenoh, t.zenoh_config_file).get_json("listen/endpoints")
        overrides = sim_peer_overrides(json.loads(raw))
    except (ZenohConfigError, ValueError) as exc:
        raise ConfigError(f"telemetry.zenoh: {exc}") from None
    prefix = t.prefix(cfg.robot.id)

    @contextmanager
    def publishing(take_fixes: Callable[[], list[Any]]) -> Iterator[FixPublisher]:
        try:
            session = open_session(None if t.zenoh_config_file else t.zenoh, t.zenoh_config_file, overrides)
        except Exception as exc:  # zenoh's ZError for configs it refuses
            raise ConfigError(f"telemetry.zenoh: cannot open the simulator's Zenoh session: {exc}") from None
        publisher = FixPublisher(session, f"{prefix}/fix", take_fixes).start()
        log.info("simulated pose fixes (sim.pose_fixes) published on %s/fix toward %s", prefix,
                 ", ".join(overrides["connect/endpoints"]))
        try:
            yield publisher
        finally:
            publisher.stop()
            close_session(session)

    return publishing
