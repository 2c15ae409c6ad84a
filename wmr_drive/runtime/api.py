"""What the daemon hands to the outside (telemetry, notify, CLI) and the commands it accepts.

The control thread fills a `CycleSample` every cycle and replaces the shared reference to it
(an atomic pointer swap, no lock, no copy on the hot path); publishers read the latest one at
their own rate. `StatusSnapshot` is built on request, off the control thread. Both are defined
in wmr_drive.core.samples (units in the field names).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

# The value types are pure and live in the core; they are re-exported here for the outside.
from wmr_drive.core.samples import CycleSample, StatusSnapshot
from wmr_drive.core.state_machine_types import STATES, CommandError

__all__ = ["STATES", "CommandError", "CycleSample", "DaemonCommands", "LocalizationCommands", "StatusSnapshot"]


class DaemonCommands(Protocol):
    """Commands the daemon accepts from any thread; each returns a JSON-able reply or raises CommandError."""

    def start_trajectory(self, spec: Mapping[str, Any]) -> dict[str, Any]:
        """Validate and start a trajectory (the mapping of trajectories.from_mapping) from the current pose."""
        ...

    def stop(self) -> dict[str, Any]:
        """Decelerate within limits to standstill and hold."""
        ...

    def estop(self) -> dict[str, Any]:
        """Zero now, drives IDLE, state ESTOP until reset."""
        ...

    def reset(self) -> dict[str, Any]:
        """Clear FAULT/ESTOP and re-arm if the cause is gone; otherwise CommandError naming the cause."""
        ...

    def set_pose(self, x_m: float, y_m: float, theta_rad: float) -> dict[str, Any]:
        """Reset odometry to this pose."""
        ...

    def running_config(self) -> dict[str, Any]:
        """The running config as plain data."""
        ...

    def cmd_vel(self, v_m_s: float, omega_rad_s: float) -> None:
        """Teleoperation setpoint; the daemon stops when these stop arriving (safety.cmd_vel_timeout_s)."""
        ...

    def latest_sample(self) -> CycleSample | None:
        """The latest cycle's sample (never mutated after it is handed over)."""
        ...

    def status(self) -> StatusSnapshot:
        """A fresh status snapshot."""
        ...

    def sample_event(self, period_s: float) -> Any:
        """A new threading.Event set after the first cycle at or after each multiple of `period_s`
        [s] of loop time: a publisher at that rate wakes once per sample it publishes (optional:
        publishers poll without it)."""
        ...

    # Optional too: `sample_call(period_s, consumer) -> cancel`, the control thread calling
    # consumer(sample) itself at that rate, for consumers that never block (runtime.commands).

    def state_changed_event(self) -> Any:
        """A threading.Event set on every state change (the status publisher clears it)."""
        ...


@runtime_checkable
class LocalizationCommands(Protocol):
    """What a daemon with localization also accepts (runtime.commands.CoreCommands does)."""

    @property
    def accepts_fixes(self) -> bool:
        """True when localization is on: the telemetry layer subscribes to `<prefix>/fix`."""
        ...

    def fix(self, x_m: float, y_m: float, theta_rad: float | None = None, t_capture_s: float | None = None,
            std_xy_m: float | None = None, std_theta_rad: float | None = None, source: str = "") -> None:
        """Queue a pose fix (t_capture_s: UNIX time or None); CommandError when it is invalid."""
        ...

    def calibration(self) -> dict[str, Any]:
        """Configured and estimated geometry with sigmas; CommandError when localization is off."""
        ...
