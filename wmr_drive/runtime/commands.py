"""The thread-safe command facade over a running ControlCore (implements runtime.api.DaemonCommands).

Validation runs on the caller's thread; the change itself is applied by the control thread at
the start of its next cycle, and the caller waits (bounded) for that cycle's answer.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from threading import Event
from typing import Any

from wmr_drive.core.state_machine_types import EStop, Reset, SetPose, StartTrajectory, Stop
from wmr_drive.runtime.api import CommandError, CycleSample, StatusSnapshot
from wmr_drive.runtime.control import ControlCore
from wmr_drive.runtime.fixes import fix_from_message

POSE_LIMIT_M = 1.0e6


class CoreCommands:
    """DaemonCommands for a ControlCore driven by a real-time runner."""

    def __init__(self, core: ControlCore, reply_timeout_s: float = 1.0) -> None:
        self.core = core
        self.reply_timeout_s = reply_timeout_s

    def _wait(self, fut: Future[dict[str, Any]], timeout_s: float | None = None) -> dict[str, Any]:
        try:
            return fut.result(timeout=timeout_s if timeout_s is not None else self.reply_timeout_s)
        except FutureTimeout:
            # Withdraw it, so a command reported as failed can never take effect later.
            if fut.cancel():
                raise CommandError("the control loop did not answer in time; the command was not applied") from None
        try:  # the loop took it up just now: its answer comes within a cycle
            return fut.result(timeout=1.0)
        except FutureTimeout:
            raise CommandError("the control loop is applying the command but did not answer in time") from None

    def start_trajectory(self, spec: Mapping[str, Any]) -> dict[str, Any]:
        parsed = self.core.validate_trajectory(spec)
        return self._wait(self.core.submit(StartTrajectory(parsed)))

    def stop(self) -> dict[str, Any]:
        return self._wait(self.core.submit(Stop()))

    def estop(self) -> dict[str, Any]:
        return self._wait(self.core.submit(EStop()))

    def reset(self) -> dict[str, Any]:
        return self._wait(self.core.submit(Reset()), self.core.params.arm_timeout_s + 1.0)

    def set_pose(self, x_m: float, y_m: float, theta_rad: float) -> dict[str, Any]:
        for name, value in (("x_m", x_m), ("y_m", y_m), ("theta_rad", theta_rad)):
            if not isinstance(value, int | float) or not math.isfinite(value) or abs(value) > POSE_LIMIT_M:
                raise CommandError(f"pose: {name} must be a finite number within ±{POSE_LIMIT_M:g}, got {value!r}")
        return self._wait(self.core.submit(SetPose(float(x_m), float(y_m), float(theta_rad))))

    def running_config(self) -> dict[str, Any]:
        return self.core.running_config()

    def cmd_vel(self, v_m_s: float, omega_rad_s: float) -> None:
        fut = self.core.set_cmd_vel(float(v_m_s), float(omega_rad_s))  # queued; not waited for (20+ Hz stream)
        fut.add_done_callback(self._count_late_rejection)

    def _count_late_rejection(self, fut: Future[dict[str, Any]]) -> None:
        # Runs on the control thread: a setpoint refused there (the state changed meanwhile) is counted.
        if not fut.cancelled() and fut.exception() is not None:
            counters = self.core.counters
            counters["cmd_vel_rejected_late"] = counters.get("cmd_vel_rejected_late", 0) + 1

    @property
    def accepts_fixes(self) -> bool:
        """True when localization is on (the telemetry layer then subscribes to `<prefix>/fix`)."""
        return self.core.params.localization is not None

    def fix(self, x_m: float, y_m: float, theta_rad: float | None = None, t_capture_s: float | None = None,
            std_xy_m: float | None = None, std_theta_rad: float | None = None, source: str = "") -> None:
        """A pose fix (t_capture_s: UNIX time, or None: arrival minus localization.latency_s); queued,
        applied by the control thread. CommandError when it is invalid or localization is off."""
        params = self.core.params.localization
        if params is None:
            raise CommandError("fix: localization is not enabled (localization.enabled: false)")
        self.core.submit_fix(fix_from_message(
            params, self.core.clock, self.core.wall_clock, x_m=x_m, y_m=y_m, theta_rad=theta_rad,
            t_capture_unix_s=t_capture_s, std_xy_m=std_xy_m, std_theta_rad=std_theta_rad, source=source))

    def calibration(self) -> dict[str, Any]:
        return self.core.calibration()

    def latest_sample(self) -> CycleSample | None:
        return self.core.latest_sample()

    def status(self) -> StatusSnapshot:
        return self.core.status()

    def sample_event(self, period_s: float) -> Event:
        return self.core.sample_event(period_s)

    def sample_call(self, period_s: float, consumer: Callable[[CycleSample], None]) -> Callable[[], None]:
        """Have the control thread call `consumer(sample)` at `1 / period_s` (see
        `ControlCore.sample_call`); returns the function that ends the calls."""
        call = self.core.sample_call(period_s, consumer)
        return lambda: self.core.remove_sample_call(call)

    def state_changed_event(self) -> Event:
        return self.core.state_changed
