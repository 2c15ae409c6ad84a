"""The safety supervisor's checks: measurements in, a fault cause (text) or None out. Pure.

spec: docs/controllers.md §7 and the daemon issue's deadlines. A cause names the wheel and what
was seen, so that FAULT states and start-up failures tell the operator what to fix.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from drivers.base import DriveStatus, WheelFeedback


@dataclass(frozen=True, slots=True)
class SafetyLimits:
    feedback_timeout_s: float  # feedback older than this is lost feedback
    heartbeat_timeout_s: float  # no proof of life from a drive for this long is a lost drive


def feedback_fault(name: str, now_s: float, feedback: WheelFeedback | None, limits: SafetyLimits) -> str | None:
    """Why this wheel's feedback cannot be trusted now, or None."""
    if feedback is None:
        return f"{name} wheel: no feedback received"
    age_s = now_s - feedback.stamp_s
    if age_s > limits.feedback_timeout_s:
        return f"{name} wheel: feedback lost ({age_s * 1e3:.0f} ms old, limit {limits.feedback_timeout_s * 1e3:.0f} ms)"
    if not (math.isfinite(feedback.angle_rad) and math.isfinite(feedback.speed_rad_s)):
        return f"{name} wheel: non-finite feedback (angle {feedback.angle_rad}, speed {feedback.speed_rad_s})"
    return None


def _error_cause(name: str, status: DriveStatus) -> str:
    text = status.error_text or "unknown"
    return f"{name} drive: error 0x{status.error_code:08X} ({text}), state {status.state}"


def refusal(name: str, status: DriveStatus) -> str | None:
    """The drive's definitive refusal of the arming attempt (`DriveStatus.refused`), or None.

    Arming fails at once on it: waiting for the arm timeout cannot change the answer.
    """
    return _error_cause(name, status) if status.refused else None


def drive_fault(
    name: str, now_s: float, status: DriveStatus, limits: SafetyLimits, *, armed_expected: bool
) -> str | None:
    """Why this drive is not fit to move the robot now, or None.

    A reboot the drive showed comes first (its configuration and position origin are gone), then an
    error it reported, before a missing heartbeat: it is the root cause more often than the
    consequence (a drive that refused its bring-up never starts its heartbeat).
    """
    if status.rebooted:
        return f"{name} drive rebooted ({status.rebooted})"
    if status.error_code or status.refused:
        return _error_cause(name, status)
    if status.alive_stamp_s is None:
        return f"{name} drive: no heartbeat received"
    age_s = now_s - status.alive_stamp_s
    if age_s > limits.heartbeat_timeout_s:
        return f"{name} drive: heartbeat missing for {age_s:.2f} s (limit {limits.heartbeat_timeout_s:.2f} s)"
    if armed_expected and not status.armed:
        detail = f", {status.error_text}" if status.error_text else ""
        return f"{name} drive: not in closed loop (state {status.state}{detail})"
    return None


def wheel_fault(
    name: str,
    now_s: float,
    feedback: WheelFeedback | None,
    status: DriveStatus,
    limits: SafetyLimits,
    *,
    armed_expected: bool = True,
) -> str | None:
    """The first reason this wheel must stop the robot, or None. Drive errors come first (more specific)."""
    return drive_fault(name, now_s, status, limits, armed_expected=armed_expected) or feedback_fault(
        name, now_s, feedback, limits
    )


def arming_failure(
    now_s: float, wheels: Sequence[tuple[str, WheelFeedback | None, DriveStatus]], limits: SafetyLimits
) -> str | None:
    """Why these wheels are not armed, root cause first, or None.

    wheels: (name, feedback, status) of each wheel. Every wheel's definitive refusal comes
    first, then every drive error, then each drive's liveness and state, then feedback: a
    refusal or an error code explains a missing heartbeat or feedback, never the reverse.
    """
    for name, _, status in wheels:
        if status.refused:
            return _error_cause(name, status)
    for name, _, status in wheels:
        if status.error_code:
            return _error_cause(name, status)
    for name, _, status in wheels:
        cause = drive_fault(name, now_s, status, limits, armed_expected=True)
        if cause is not None:
            return cause
    for name, feedback, _ in wheels:
        cause = feedback_fault(name, now_s, feedback, limits)
        if cause is not None:
            return cause
    return None
