"""The robot commission moves (I/O): the config's daemon in lock-step against its simulator, or in real time.

Both record every cycle's sample (the control thread calls the recorder after each cycle) and
every pose fix handed to the loop (the fix queue is tapped: the simulated source's fixes in
lock-step, `<prefix>/fix` over Zenoh in real time), and move the wheels only through the
state machine's wheel test (per-wheel speeds as a teleop setpoint: the limiter, the limits, the
cmd_vel timeout, at most 0.15 m/s at the rim). Every ending of a move that is not its own end (a
watch's verdict, a fault, an e-stop, Ctrl-C) stops the wheels; leaving the `with` block sends
zero and disables both drives (in real time: tools/calibrate/live.RealtimeDaemon).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass
from types import TracebackType
from typing import Any

from wmr_drive.config import Config
from wmr_drive.core.localization import PoseFix
from wmr_drive.core.samples import CycleSample
from wmr_drive.core.state_machine_types import ARMED_STATES, State, Stop, WheelTest
from wmr_drive.runtime.control import ControlCore
from wmr_drive.tools.calibrate.live import RunAborted

__all__ = ["LiveRobot", "LockstepRobot", "Recorded", "RunAborted", "Watch"]

Watch = Callable[[], str | None]
"""Called while a move runs: a reason to stop it at once, or None."""

_RESEND_S = 0.1  # the wheel test is re-sent this often (well within the cmd_vel timeout) [s]
_POLL_S = 0.01  # real time: how often the main thread looks [s]
_NAN_POSE = (math.nan, math.nan, math.nan)


@dataclass(frozen=True, slots=True)
class Recorded:
    """One cycle: its sample and the simulator's true pose (NaN on a real robot)."""

    sample: CycleSample
    truth: tuple[float, float, float]


class _Base:
    """What both robots share: the recorder, the fix tap, the moves on top of `_wait`."""

    core: ControlCore

    def _attach(self, core: ControlCore, truth: Callable[[], tuple[float, float, float]]) -> None:
        self.core = core
        self.period_s = core.period_s
        self.records: list[Recorded] = []
        self.fixes: list[PoseFix] = []
        core.sample_call(0.0, lambda s: self.records.append(Recorded(s, truth())))
        submit = core.submit_fix

        def tap(fix: PoseFix) -> None:  # every fix the loop is handed, for the floor's judgement
            self.fixes.append(fix)
            submit(fix)

        core.submit_fix = tap  # type: ignore[method-assign]

    @property
    def sample(self) -> CycleSample | None:
        return self.core.latest_sample()

    def bus_voltages(self, wait_s: float = 0.2) -> dict[str, float | None]:
        """Each drive's bus voltage [V] where the drive reports it on request (ODrive: Get_Bus_Voltage_Current,
        asked once from the control thread, answered within wait_s [s]); None when it did not answer,
        and no entry for a drive that has no such request."""
        drives = {name: d for name, d in (("right", self.core.right), ("left", self.core.left))
                  if callable(getattr(d, "request_bus_voltage", None))}
        if not drives:
            return {}
        asked = [False]

        def ask(sample: CycleSample) -> None:
            if not asked[0]:
                asked[0] = True
                for drive in drives.values():
                    getattr(drive, "request_bus_voltage")(sample.t_s)  # noqa: B009 (not every WheelDrive has it)

        self.core.sample_call(0.0, ask)
        self._wait(wait_s, "bring-up")
        return {name: getattr(d, "bus_voltage_v", None) for name, d in drives.items()}

    def _check(self, label: str) -> None:
        core = self.core
        if core.startup_failure is not None:
            raise RunAborted(f"{label}: the drives did not arm: {core.startup_failure}")
        if core.fault is not None or core.state in (State.FAULT, State.ESTOP):
            raise RunAborted(f"{label}: the daemon stopped the drives ({core.state.value}): {core.fault}")

    def _wait(self, seconds: float, label: str, each: Callable[[], None] | None = None) -> None:
        raise NotImplementedError

    def hold(self, seconds: float, label: str = "waiting") -> None:
        """The loop runs on for `seconds` [s], the wheels at rest (the same checks)."""
        self._wait(seconds, label)

    def arm(self, timeout_s: float) -> None:
        """Until the drives are armed (IDLE), RunAborted when they are not within timeout_s [s]."""
        waited = 0.0
        while self.core.state not in ARMED_STATES:
            if waited > timeout_s:
                raise RunAborted(f"bring-up: the drives were not armed within {timeout_s:g} s "
                                 f"(state {self.core.state.value})")
            self._wait(0.05, "bring-up")
            waited += 0.05

    def drive_wheels(self, right_rad_s: float, left_rad_s: float, seconds: float, *, label: str,
                     watch: Watch | None = None, settle_s: float = 0.5) -> str | None:
        """Wheel speeds (right, left) [rad/s] for `seconds` [s], then a stop and settle_s [s] at rest.
        Returns the watch's reason when it stopped the move early (the wheels stopped: zero), else None."""
        self._submit(WheelTest(right_rad_s, left_rad_s, self.core.clock()), label)
        sent_s = self.core.clock()
        reason: str | None = None

        def each() -> None:
            nonlocal sent_s, reason
            if reason is not None:
                return
            reason = watch() if watch is not None else None
            if reason is not None:
                self._submit(Stop(), label)  # at once: the limiter ramps both wheels to zero
            elif self.core.clock() - sent_s >= _RESEND_S:
                sent_s = self.core.clock()
                self._submit(WheelTest(right_rad_s, left_rad_s, sent_s), label)

        self._wait(seconds, label, each)
        if reason is None:
            self._submit(Stop(), label)
        self._wait(settle_s, label)
        return reason

    def _submit(self, command: WheelTest | Stop, label: str) -> None:
        self._check(label)
        self.core.submit(command)


class LockstepRobot(_Base):
    """The config's daemon against its simulated robot, one cycle per period on simulated time."""

    def __init__(self, cfg: Config) -> None:
        from wmr_drive.tools.lockstep import LockstepSession

        self.session = LockstepSession(cfg)
        self._attach(self.session.core, lambda: self.session.truth)

    def __enter__(self) -> LockstepRobot:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        try:
            self.session.shut_down()  # zero and IDLE reach the simulated drives, whatever happened
        finally:
            self.session.close()

    @property
    def t_s(self) -> float:
        return self.session.t_s

    def _wait(self, seconds: float, label: str, each: Callable[[], None] | None = None) -> None:
        for _ in range(max(1, round(seconds / self.period_s))):
            try:
                self.session.step()
            except RuntimeError as exc:  # the daemon faulted: its own state machine stopped the drives
                raise RunAborted(f"{label}: {exc}") from None
            self._check(label)
            if each is not None:
                each()


class LiveRobot(_Base):
    """The config's daemon in real time (its drives, or the embedded simulator), telemetry on when
    pose fixes are needed (the `<prefix>/fix` subscriber)."""

    def __init__(self, cfg: Config, *, fixes: bool) -> None:
        from wmr_drive.tools.calibrate.live import RealtimeDaemon

        self._stack = ExitStack()
        self.daemon = self._stack.enter_context(RealtimeDaemon(cfg, telemetry=fixes))
        self._attach(self.daemon.core, lambda: _NAN_POSE)
        self._t0_s = time.monotonic()
        self.daemon.start()

    def __enter__(self) -> LiveRobot:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self._stack.close()  # zero and IDLE on both drives, whatever happened

    @property
    def t_s(self) -> float:
        return time.monotonic() - self._t0_s

    def _wait(self, seconds: float, label: str, each: Callable[[], None] | None = None) -> None:
        end = time.monotonic() + seconds
        while True:
            self.daemon.check(label)
            self._check(label)
            if each is not None:
                each()
            left = end - time.monotonic()
            if left <= 0.0:
                return
            time.sleep(min(_POLL_S, left))


def drive_info(core: Any) -> dict[str, dict[str, Any]]:
    """Each drive's status as the daemon sees it (state, error, firmware and what the driver tells)."""
    return dict(core.status().drives)
