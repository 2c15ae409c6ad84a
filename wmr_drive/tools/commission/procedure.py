"""The moves of a commissioning session and what they showed (I/O through a `Robot`).

On blocks: each configured drive in turn, right first, spins its wheel slowly forward for about
2 s while the other holds zero; its own encoder is judged while it spins (not moving, or the
wrong sign: stop at once); then the operator says what turned (findings.judge_answers). The
floor mode is in floor_run.py, the dynamics steps in dynamics_run.py.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from wmr_drive.core.localization import PoseFix
from wmr_drive.core.samples import CycleSample
from wmr_drive.tools.commission.findings import (
    ANSWERS,
    Answer,
    BlocksVerdict,
    DriveRole,
    Finding,
    Wheel,
    judge_answers,
    judge_encoder,
    parse_answer,
)
from wmr_drive.tools.commission.robot import Recorded, Watch
from wmr_drive.tools.commission.steps import SpeedLimits, safe_speeds

__all__ = ["Ask", "InputEnded", "Robot", "SessionResult", "motion_watch", "run_blocks", "speed_limits"]

Ask = Callable[[str], str]
Say = Callable[[str], None]

BLOCKS_RIM_SPEED_M_S = 0.05  # the on-blocks spin, slow enough to watch [m/s at the rim]
BLOCKS_SPIN_S = 2.0
MOTION_CHECK_AFTER_S = 0.6  # a drive's encoder is judged from this long into its move [s]
MOTION_WINDOW_S = 0.2  # over the last this long [s]
ASK_TRIES = 3


class InputEnded(RuntimeError):
    """The operator's input ended (EOF) or gave no valid answer: nothing is changed."""


class Robot(Protocol):
    """What the procedures need (robot.LockstepRobot, robot.LiveRobot)."""

    period_s: float
    records: list[Recorded]
    fixes: list[PoseFix]
    core: Any

    @property
    def t_s(self) -> float: ...

    @property
    def sample(self) -> CycleSample | None: ...

    def arm(self, timeout_s: float) -> None: ...

    def bus_voltages(self, wait_s: float = 0.2) -> dict[str, float | None]: ...

    def hold(self, seconds: float, label: str = "waiting") -> None: ...

    def drive_wheels(self, right_rad_s: float, left_rad_s: float, seconds: float, *, label: str,
                     watch: Watch | None = None, settle_s: float = 0.5) -> str | None: ...


@dataclass
class SessionResult:
    """Everything a session found: findings, the mapping, the changes, the identified dynamics."""

    findings: list[Finding] = field(default_factory=list)
    roles: tuple[DriveRole, DriveRole] | None = None
    changes: dict[str, Any] = field(default_factory=dict)
    dynamics: dict[str, Any] = field(default_factory=dict)  # wheel -> WheelDynamicsFit
    windows: dict[str, tuple[int, int]] = field(default_factory=dict)  # wheel -> records [start, end)
    geometry: Any = None  # floor: floor.Geometry
    drives: dict[str, Any] = field(default_factory=dict)  # the drives' status at bring-up
    directions: dict[str, int] | None = None  # drives.<wheel>.direction as configured
    stopped: bool = False

    def add(self, *findings: Finding) -> None:
        self.findings.extend(findings)
        self.stopped = self.stopped or any(f.stop for f in findings)


def speed_limits(core: Any) -> SpeedLimits:
    p, g = core.params, core.geometry
    return SpeedLimits(p.wheel_speed_limit_rad_s, p.linear_speed_limit_m_s, p.angular_speed_limit_rad_s,
                       g.right_radius_m, g.left_radius_m, g.track_half_width_m)


def wheel_speeds(drive: Wheel, speed_rad_s: float, lim: SpeedLimits) -> tuple[float, float]:
    """(right, left) [rad/s] turning only `drive`, within the limits."""
    return safe_speeds(speed_rad_s, 0.0, lim) if drive == "right" else safe_speeds(0.0, speed_rad_s, lim)


def _measured(records: list[Recorded], drive: Wheel, since: int, window: int) -> tuple[float, float]:
    """Mean command and measured speed [rad/s] of `drive` over the last `window` records after `since`."""
    rows = records[max(since, len(records) - window):]
    if not rows:
        return math.nan, math.nan
    cmd = [r.sample.right_cmd_rad_s if drive == "right" else r.sample.left_cmd_rad_s for r in rows]
    meas = [r.sample.right_rad_s if drive == "right" else r.sample.left_rad_s for r in rows]
    return sum(cmd) / len(cmd), sum(meas) / len(meas)


def motion_watch(robot: Robot, drive: Wheel, found: list[Finding], also: Watch | None = None) -> Watch:
    """A move's watch: from MOTION_CHECK_AFTER_S on, the drive's encoder must follow its command
    (findings.judge_encoder); a disagreement is appended to `found` and stops the move."""
    start = len(robot.records)
    after = round(MOTION_CHECK_AFTER_S / robot.period_s)
    window = max(1, round(MOTION_WINDOW_S / robot.period_s))

    def watch() -> str | None:
        if also is not None and (reason := also()) is not None:
            return reason
        if len(robot.records) - start < after:
            return None
        cmd, meas = _measured(robot.records, drive, start, window)
        if not (math.isfinite(cmd) and abs(cmd) > 1e-6):
            return None
        finding = judge_encoder(drive, cmd, meas)
        if finding is None:
            return None
        found.append(finding)
        return finding.text

    return watch


def ask_answer(ask: Ask, drive: Wheel) -> Answer:
    """One line from the operator about the drive just spun; asked again on a line it cannot read."""
    question = f"which wheel turned when the {drive} drive was told forward? [{' | '.join(ANSWERS)}] "
    for _ in range(ASK_TRIES):
        try:
            line = ask(question)
        except EOFError:
            raise InputEnded(f"the input ended before the answer for the {drive} drive") from None
        try:
            return parse_answer(line)
        except ValueError as exc:
            question = f"{exc}; again: "
    raise InputEnded(f"no valid answer for the {drive} drive in {ASK_TRIES} tries")


def run_blocks(robot: Robot, result: SessionResult, ask: Ask, say: Say) -> BlocksVerdict | None:
    """Spin each drive, judge its encoder, ask; the verdict (None when a drive's encoder stopped it)."""
    lim = speed_limits(robot.core)
    answers: dict[str, Answer] = {}
    for drive in ("right", "left"):
        radius_m = lim.right_radius_m if drive == "right" else lim.left_radius_m
        right, left = wheel_speeds(drive, BLOCKS_RIM_SPEED_M_S / radius_m, lim)
        say(f"spinning the {drive} drive forward ({max(abs(right), abs(left)):.2f} rad/s) for "
            f"{BLOCKS_SPIN_S:g} s: watch which wheel turns and which way")
        found: list[Finding] = []
        robot.drive_wheels(right, left, BLOCKS_SPIN_S, label=f"{drive} spin", watch=motion_watch(robot, drive, found))
        if found:
            result.add(*found)
            return None
        answers[drive] = ask_answer(ask, drive)
    verdict = judge_answers(answers["right"], answers["left"], result.directions)
    result.add(*verdict.findings)
    result.roles = verdict.roles
    return verdict
