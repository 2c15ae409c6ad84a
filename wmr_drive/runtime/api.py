"""What the daemon hands to the outside (telemetry, notify, CLI) and the commands it accepts.

The control thread fills a `CycleSample` every cycle and replaces the shared reference to it
(an atomic pointer swap, no lock, no copy on the hot path); publishers read the latest one at
their own rate. `StatusSnapshot` is built on request, off the control thread.

Units are in the field names. `wall_time_s` is UNIX time (so other processes on the same host
can measure latency); `t_s` is the control loop's own clock (monotonic, or simulated time).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

STATES = ("STARTING", "IDLE", "TRACKING", "TELEOP", "FAULT", "ESTOP", "STOPPING")


@dataclass(slots=True)
class CycleSample:
    """One control cycle's outcome."""

    seq: int = 0
    t_s: float = 0.0
    wall_time_s: float = 0.0
    # Dead-reckoned pose and body velocity.
    x_m: float = 0.0
    y_m: float = 0.0
    theta_rad: float = 0.0
    v_m_s: float = 0.0
    omega_rad_s: float = 0.0
    # Reference at this instant (equal to the pose when nothing is tracked).
    x_ref_m: float = 0.0
    y_ref_m: float = 0.0
    theta_ref_rad: float = 0.0
    v_ref_m_s: float = 0.0  # reference velocity (0 when nothing is tracked)
    omega_ref_rad_s: float = 0.0
    # Tracking errors (spec §5).
    along_track_m: float = 0.0
    cross_track_m: float = 0.0
    distance_m: float = 0.0
    heading_rad: float = 0.0
    # Wheels: command sent this cycle, measured speed, measured angle.
    right_cmd_rad_s: float = 0.0
    right_rad_s: float = 0.0
    right_angle_rad: float = 0.0
    left_cmd_rad_s: float = 0.0
    left_rad_s: float = 0.0
    left_angle_rad: float = 0.0
    state: str = "STARTING"


@dataclass(slots=True)
class StatusSnapshot:
    """The daemon's state, for `<prefix>/status` and sd_notify STATUS=."""

    state: str
    fault: str | None
    controller: str
    trajectory: dict[str, Any] | None  # {"kind": "line", "progress": 0.42} or None
    loop: dict[str, float]  # rate_hz, lateness_p99_us, cycle_p99_us, overruns
    drives: dict[str, dict[str, Any]]  # {"right": {"state": "CLOSED_LOOP_CONTROL", "error": 0, ...}}
    counters: dict[str, int] = field(default_factory=dict)  # bad_frames, ... (telemetry adds its own)


class CommandError(Exception):
    """A command was rejected; the message says what was wrong. A rejected command changes nothing."""


class DaemonCommands(Protocol):
    """Commands the daemon accepts from any thread; each returns a JSON-able reply or raises CommandError."""

    def start_trajectory(self, spec: Mapping[str, Any]) -> dict[str, Any]:
        """Validate and start a trajectory (a mapping for trajectory_specs.parse_trajectory) from the current pose."""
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

    def sample_event(self) -> Any:
        """A threading.Event set after every cycle's sample (optional: publishers poll without it)."""
        ...

    def state_changed_event(self) -> Any:
        """A threading.Event set on every state change (the status publisher clears it)."""
        ...
