"""Whether a wheel angle step is one the wheel could have turned, or a restarted counter. Pure.

A drive that reboots restarts its position (an ODrive's pos_estimate, a CiA 402 drive's
0x6064, a RoboClaw's encoder count): its next reading jumps. Odometry integrating that step
would jump the pose; a step larger than twice the wheel speed limit over the elapsed time,
plus `JUMP_MARGIN_RAD`, cannot be motion, so the odometry re-seeds on it instead.
"""

from __future__ import annotations

from typing import Final

from drivers.base import WheelFeedback

__all__ = ["JUMP_MARGIN_RAD", "JumpGuard", "angle_jump"]

JUMP_MARGIN_RAD: Final = 0.5  # [rad] beyond twice the speed limit: quantisation, one late frame


def angle_jump(name: str, angle_rad: float, last_rad: float, dt_s: float, speed_limit_rad_s: float) -> str | None:
    """The cause text if the step from last_rad to angle_rad [rad] in dt_s [s] is impossible, else None."""
    limit_rad = 2.0 * speed_limit_rad_s * dt_s + JUMP_MARGIN_RAD
    step_rad = angle_rad - last_rad
    if abs(step_rad) <= limit_rad:
        return None
    return (f"{name} wheel: angle jumped by {step_rad:+.2f} rad in {dt_s * 1e3:.0f} ms (limit {limit_rad:.2f} rad): "
            "its drive restarted its position counter")


class JumpGuard:
    """The wheel angles of the last odometry step; `check` names an impossible step since then."""

    __slots__ = ("_last", "speed_limit_rad_s")

    def __init__(self, speed_limit_rad_s: float) -> None:
        self.speed_limit_rad_s = speed_limit_rad_s
        self._last: tuple[WheelFeedback, WheelFeedback] | None = None

    def check(self, right: WheelFeedback, left: WheelFeedback, *, seeded: bool) -> str | None:
        """The cause if either wheel's angle step since the last call is impossible (only once the
        odometry is seeded: the first readings after a re-seed are taken as they are)."""
        last, self._last = self._last, (right, left)
        if last is None or not seeded:
            return None
        limit = self.speed_limit_rad_s
        return angle_jump("right", right.angle_rad, last[0].angle_rad, right.stamp_s - last[0].stamp_s, limit) or \
            angle_jump("left", left.angle_rad, last[1].angle_rad, left.stamp_s - last[1].stamp_s, limit)
