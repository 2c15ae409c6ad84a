"""The simulated pose reference (sim.pose_fixes) into the daemon, by the path a real source takes.

Lock-step (`simulate`, calibration and benchmark sessions): after the robot has advanced to t,
the fixes that have arrived by t are handed to `ControlCore.submit_fix` (the control thread's
fix queue), before the cycle at t: the same queue the Zenoh subscriber fills in `run`. The
loop's clock is simulated time, so the stamp is the source's capture stamp as it is (including
its clock offset).

Real time (`run` with the embedded simulator): `FixPublisher` publishes each arrived fix as JSON
on `<prefix>/fix` over Zenoh, the key and format of a real source (x_m, y_m, theta_rad,
t_capture_s as UNIX time, std_xy_m, std_theta_rad, source), where the daemon's own subscriber
receives it.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable
from contextlib import ExitStack
from typing import Any, Protocol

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


class FixRobot(Protocol):
    def take_fixes(self) -> list[Any]:
        """The simulated fixes that have arrived by the robot's time (sim_bus SimFix)."""
        ...


def to_pose_fix(fix: SimFixLike, t_capture_s: float) -> PoseFix:
    """The estimator's PoseFix for a simulated fix captured at t_capture_s [s, the control loop's clock]."""
    return PoseFix(x_m=fix.x_m, y_m=fix.y_m, theta_rad=fix.theta_rad, t_capture_s=t_capture_s,
                   std_xy_m=fix.std_xy_m, std_theta_rad=fix.std_theta_rad, source=fix.source)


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
        self.delivered = 0

    def deliver(self) -> int:
        """Submit every fix that has arrived by now; returns how many."""
        if self._take is None:
            return 0
        fixes = self._take()
        for fix in fixes:
            self._core.submit_fix(to_pose_fix(fix, fix.t_capture_s))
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
