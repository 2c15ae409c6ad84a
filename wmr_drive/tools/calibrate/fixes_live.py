"""`calibrate fixes --live`: the guided run on the robot of the config, in real time, fixes over Zenoh.

A `GuidedSession` (tools/calibrate/fixes.py) on the daemon in real time (tools/calibrate/live's
RealtimeDaemon: the config's drives, or its embedded simulator), localization on, the fixes
arriving on `<prefix>/fix` from the user's source (motion capture, tags, ...) through the daemon's
own subscriber, exactly as in `run`; with `sim.pose_fixes` the embedded simulator publishes there.
Safety: the robot does not move before a fix has initialised the filter (`start()` waits for it,
RunAborted when none comes within init_timeout_s); while driving, no accepted fix for longer than
fix_timeout_s aborts the run (the estimator is lost); every ending stops the robot (zero, IDLE).
The daemon must not be running meanwhile: this process owns the bus.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from types import TracebackType
from typing import Any

from wmr_drive.config import Config
from wmr_drive.core.samples import CycleSample
from wmr_drive.core.state_machine_types import ARMED_STATES
from wmr_drive.tools.calibrate.live import RealtimeDaemon, RunAborted

_POLL_S = 0.05  # how often the main thread looks at the loop [s]


def zenoh_where(cfg: Config) -> str:
    """Where this process's Zenoh session listens and connects, for an error message."""
    t = cfg.telemetry
    if t.zenoh_config_file:
        return f"see {t.zenoh_config_file}"
    parts = [f"{kind} {', '.join(map(str, t.zenoh.get(f'{kind}/endpoints', [])))}"
             for kind in ("listen", "connect") if t.zenoh.get(f"{kind}/endpoints")]
    return "; ".join(parts) or "zenoh defaults (scouting)"


class LiveFixSession:
    """The robot in real time with the estimator fed by `<prefix>/fix`; a context manager (stops it)."""

    def __init__(self, cfg: Config, *, init_timeout_s: float = 10.0, fix_timeout_s: float = 2.0,
                 settle_s: float = 1.0, trajectory_timeout_s: float = 900.0,
                 progress: Callable[[str], None] | None = None) -> None:
        self._daemon = RealtimeDaemon(cfg, telemetry=True)
        self._where = zenoh_where(cfg)
        self._init_timeout_s = init_timeout_s
        self._fix_timeout_s = fix_timeout_s
        self._settle_s = settle_s
        self._trajectory_timeout_s = trajectory_timeout_s
        self._say = progress or (lambda _text: None)
        self._t0_s: float | None = None

    def __enter__(self) -> LiveFixSession:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        self._daemon.close()

    @property
    def key(self) -> str:
        return f"{self._daemon.prefix}/fix"

    @property
    def core(self) -> Any:
        return self._daemon.core

    @property
    def t_s(self) -> float:
        """Seconds since start() [s]."""
        return 0.0 if self._t0_s is None else time.monotonic() - self._t0_s

    @property
    def sample(self) -> CycleSample | None:
        return self._daemon.sample

    def start(self) -> None:
        """Arm the drives and wait (robot still) until a fix has initialised the filter."""
        self._daemon.start()
        self._t0_s = time.monotonic()
        self._say(f"drives arming; waiting for the first pose fix on {self.key} ...")
        deadline = self._t0_s + self._init_timeout_s
        while True:
            self._daemon.check("start-up")
            sample = self.sample
            loc = None if sample is None else sample.localization
            if (sample is not None and loc is not None and loc.source == "fused" and loc.mode == "fused"
                    and self.core.state in ARMED_STATES):
                self._say(f"filter initialised by the fixes at x {sample.x_m:+.3f} y {sample.y_m:+.3f} m "
                          f"theta {sample.theta_rad:+.3f} rad; driving")
                return
            if time.monotonic() > deadline:
                raise RunAborted(f"no pose fix on {self.key} within {self._init_timeout_s:g} s: is the source "
                                 f"running? zenoh endpoints: {self._where}; {self.received()}")
            time.sleep(_POLL_S)

    def received(self) -> str:
        """What arrived on `<prefix>/fix` so far: messages, and what the estimator did with them."""
        counters = self._daemon.telemetry.counters() if self._daemon.telemetry is not None else {}
        text = (f"received {counters.get('fixes_received', 0)} fix message(s), "
                f"{counters.get('rejected_fixes', 0)} rejected as invalid")
        sample = self.sample
        loc = None if sample is None else sample.localization
        if loc is not None:
            age = "never" if loc.last_fix_age_s is None else f"{loc.last_fix_age_s:.1f} s ago"
            text += (f"; the estimator accepted {loc.accepted}, rejected {loc.rejected} (gate), "
                     f"{loc.too_old} too old, {loc.out_of_range} out of range; mode {loc.mode}, last accepted {age}")
        return text

    def _watch_fixes(self) -> None:
        """RunAborted once no fix has been accepted for fix_timeout_s: the estimate is drifting."""
        sample = self.sample
        loc = None if sample is None else sample.localization
        age = None if loc is None else loc.last_fix_age_s
        if age is None or age > self._fix_timeout_s:
            raise RunAborted(f"estimator lost: no pose fix accepted on {self.key} for more than "
                             f"{self._fix_timeout_s:g} s; {self.received()}")

    def run_for(self, seconds: float) -> None:
        """The loop runs on for `seconds` [s]; the same checks as while driving."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self._daemon.check("waiting")
            self._watch_fixes()
            time.sleep(min(_POLL_S, max(0.0, end - time.monotonic())))

    def run_trajectory(self, trajectory: Mapping[str, Any]) -> None:
        self._daemon.start_trajectory(trajectory)
        self._daemon.wait_trajectory(str(trajectory.get("kind", "trajectory")), settle_s=self._settle_s,
                                     timeout_s=self._trajectory_timeout_s, watch=self._watch_fixes)
