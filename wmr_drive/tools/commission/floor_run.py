"""On the floor: the moves, judged from the pose fixes as they arrive (I/O through a procedure.Robot).

In order, every move planned from what the last one showed, every one guarded (the 1 m box
around the start, the wrong way by more than a few centimetres, a probe moving more than a
pivot can): a tiny pivot of each drive (the mapping, floor.pivot_role) and its way back; with the
mapping known, a larger pivot of each wheel forward and back, a spin on the spot each way and a
straight move forward and back (the scales and the track, floor.solve_geometry). The robot
rests before and after each move so the fixes of the rest give its pose.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from wmr_drive.tools.commission.findings import DriveRole, Finding, Wheel, mapping_findings
from wmr_drive.tools.commission.floor import (
    BOX_HALF_M,
    Guard,
    MoveObservation,
    Pose,
    guard_verdict,
    in_start_frame,
    mean_pose,
    pivot_role,
    solve_geometry,
)
from wmr_drive.tools.commission.procedure import Robot, SessionResult, motion_watch, speed_limits
from wmr_drive.tools.commission.robot import RunAborted, Watch
from wmr_drive.tools.commission.steps import safe_speeds

__all__ = ["run_floor"]

Say = Callable[[str], None]
REST_S = 1.0  # at rest before each pose is taken [s]
POSE_WINDOW_S = 0.7  # the fixes captured in the last this long of a rest give the pose [s]
GUARD_FIXES = 3  # the guard judges the mean of the latest this many fixes
FIX_TIMEOUT_S = 1.0  # a move stops when no fix arrived for this long [s]
PROBE_TRAVEL_M, PROBE_RIM_M_S = 0.06, 0.04  # the first pivot of each drive: tiny and slow
PIVOT_TRAVEL_M, SPIN_TRAVEL_M, STRAIGHT_M, MOVE_RIM_M_S = 0.2, 0.2, 0.3, 0.1


class _Floor:
    def __init__(self, robot: Robot, say: Say) -> None:
        self.robot, self.say = robot, say
        self.lim = speed_limits(robot.core)
        self.origin: Pose | None = None

    def rest_pose(self, label: str) -> Pose:
        self.robot.hold(REST_S, label)
        now = self.robot.core.clock()
        fixes = [(f.x_m, f.y_m, f.theta_rad) for f in self.robot.fixes if f.t_capture_s >= now - POSE_WINDOW_S]
        try:
            pose = mean_pose(fixes)
        except ValueError as exc:
            raise RunAborted(f"{label}: {exc}") from None
        if pose is None:
            raise RunAborted(f"{label}: no pose fix within {POSE_WINDOW_S:g} s: is the fix source running?")
        return pose

    def guard_watch(self, guard: Guard) -> Watch:
        def watch() -> str | None:
            fixes = self.robot.fixes[-GUARD_FIXES:]
            if not fixes or self.robot.core.clock() - fixes[-1].t_capture_s > FIX_TIMEOUT_S + 0.5:
                return f"no pose fix for more than {FIX_TIMEOUT_S:g} s"
            try:
                now = mean_pose([(f.x_m, f.y_m, f.theta_rad) for f in fixes])
            except ValueError as exc:
                return str(exc)
            return None if now is None else guard_verdict(guard, now)
        return watch

    def move(self, speeds: tuple[float, float], travel_m: float, rim_m_s: float, guard: Guard,
             label: str, result: SessionResult, drive: Wheel | None = None) -> tuple[float, float, Pose] | None:
        """Wheel speeds (a direction, scaled so the faster rim runs at rim_m_s) until that rim has
        travelled travel_m; the commanded travel of each drive [m, signed] and the pose at rest
        after; None when a guard stopped it (its finding added)."""
        r_m, l_m = speeds[0] * self.lim.right_radius_m, speeds[1] * self.lim.left_radius_m
        scale = rim_m_s / max(abs(r_m), abs(l_m))
        right, left = safe_speeds(speeds[0] * scale, speeds[1] * scale, self.lim)
        rim = max(abs(right) * self.lim.right_radius_m, abs(left) * self.lim.left_radius_m)
        start = len(self.robot.records)
        found: list[Finding] = []
        watch = self.guard_watch(guard)
        if drive is not None:
            watch = motion_watch(self.robot, drive, found, also=watch)
        reason = self.robot.drive_wheels(right, left, travel_m / rim, label=label, watch=watch)
        pose = self.rest_pose(label)
        if reason is not None:
            result.add(*(found or [Finding("wrong_way", drive, f"{label}: {reason}; stopped at once", stop=True)]))
            return None
        rows = self.robot.records[start:]
        dt = self.robot.period_s
        c_r = sum(r.sample.right_cmd_rad_s for r in rows) * dt * self.lim.right_radius_m
        c_l = sum(r.sample.left_cmd_rad_s for r in rows) * dt * self.lim.left_radius_m
        return c_r, c_l, pose


def _probe(f: _Floor, result: SessionResult) -> tuple[DriveRole, DriveRole] | None:
    roles: list[DriveRole] = []
    for drive in ("right", "left"):
        start = f.rest_pose(f"{drive} probe")
        assert f.origin is not None
        guard = Guard(f.origin, start, max_motion_m=PROBE_TRAVEL_M)  # a pivot moves the centre half of it
        unit = (1.0, 0.0) if drive == "right" else (0.0, 1.0)
        f.say(f"probe: the {drive} drive alone, {100 * PROBE_TRAVEL_M:.0f} cm of wheel travel forward")
        out = f.move(unit, PROBE_TRAVEL_M, PROBE_RIM_M_S, guard, f"{drive} probe", result, drive)
        if out is None:
            return None
        c_r, c_l, end = out
        role, finding = pivot_role(drive, start, end, c_r if drive == "right" else c_l, f.lim.track_half_width_m)
        if finding is not None or role is None:
            result.add(finding or Finding("no_motion", drive, "no pivot", stop=True))
            return None
        roles.append(role)
        f.say(f"  the {drive} drive turns the {role.wheel} wheel {'forward' if role.sign > 0 else 'backward'}")
        back = f.move((-unit[0], -unit[1]), PROBE_TRAVEL_M, PROBE_RIM_M_S,
                      Guard(f.origin, end, max_motion_m=PROBE_TRAVEL_M), f"{drive} probe back", result, drive)
        if back is None:
            return None
    if roles[0].wheel == roles[1].wheel:
        result.add(Finding("cross_wired", None, f"both drives turn the {roles[0].wheel} wheel: cross-wired or a "
                           "duplicated id; stopped", stop=True))
        return None
    return roles[0], roles[1]


def _wheels(roles: tuple[DriveRole, DriveRole], right_wheel: float, left_wheel: float) -> tuple[float, float]:
    """Drive commands (configured right, left) that turn the physical wheels at these relative speeds."""
    by_wheel = {role.wheel: role for role in roles}
    want = {"right": right_wheel, "left": left_wheel}
    cmd = {by_wheel[w].drive: by_wheel[w].sign * want[w] for w in ("right", "left")}
    return cmd["right"], cmd["left"]


def _measure_moves(f: _Floor, roles: tuple[DriveRole, DriveRole], result: SessionResult) -> list[MoveObservation]:
    """Pivots of each wheel, a spin each way, a straight move forward and back, all with the mapping."""
    plan: list[tuple[str, float, float, float, int, int]] = []  # kind, wheel speeds, travel, signs
    for wheel in ("right", "left"):
        turn = 1 if wheel == "right" else -1
        unit = (1.0, 0.0) if wheel == "right" else (0.0, 1.0)
        plan += [(f"pivot_{wheel}", unit[0], unit[1], PIVOT_TRAVEL_M, 1, turn),
                 (f"pivot_{wheel}", -unit[0], -unit[1], PIVOT_TRAVEL_M, -1, -turn)]
    plan += [("spin", 1.0, -1.0, SPIN_TRAVEL_M, 0, 1), ("spin", -1.0, 1.0, SPIN_TRAVEL_M, 0, -1),
             ("straight", 1.0, 1.0, STRAIGHT_M, 1, 0), ("straight", -1.0, -1.0, STRAIGHT_M, -1, 0)]
    moves: list[MoveObservation] = []
    drive_of: dict[str, str] = {role.wheel: role.drive for role in roles}
    for kind, wr, wl, travel_m, fwd, turn in plan:
        start = f.rest_pose(kind)
        assert f.origin is not None
        guard = Guard(f.origin, start, forward_sign=fwd, turn_sign=turn)
        f.say(f"{kind}: wheels ({wr:+g}, {wl:+g}), {100 * travel_m:.0f} cm")
        out = f.move(_wheels(roles, wr, wl), travel_m, MOVE_RIM_M_S, guard, kind, result)
        if out is None:
            return moves
        c_r, c_l, end = out
        forward_m, left_m, turn_rad = in_start_frame(start, end)
        # a pivot's kind is by configured drive (the scales are per drive)
        named = kind if not kind.startswith("pivot") else f"pivot_{drive_of[kind[6:]]}"
        moves.append(MoveObservation(named, abs(c_r), abs(c_l), abs(turn_rad), math.hypot(forward_m, left_m)))
    return moves


def run_floor(robot: Robot, result: SessionResult, say: Say) -> Callable[[], Watch | None]:
    """The probes, the measuring moves, and their findings; result.roles and result.geometry set.
    Returns what guards later moves (the dynamics steps): a watch of the box around the start."""
    f = _Floor(robot, say)
    origin = f.origin = f.rest_pose("start")
    say(f"start pose from the fixes: x {origin.x_m:+.3f} y {origin.y_m:+.3f} m, "
        f"theta {math.degrees(origin.theta_rad):+.1f} deg; staying within {BOX_HALF_M:g} m of it")

    def box_guard() -> Watch | None:
        return f.guard_watch(Guard(origin, origin))

    roles = _probe(f, result)
    if roles is None:
        return box_guard
    result.roles = roles
    result.add(*mapping_findings(roles, result.directions))
    moves = _measure_moves(f, roles, result)
    if not result.stopped:
        result.geometry = solve_geometry(moves)
    return box_guard
