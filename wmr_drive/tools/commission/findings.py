"""On blocks: from the operator's two answers and each drive's encoder to findings (pure).

The drive configured as right is spun forward, the operator says which physical wheel turned and
which way (`right forward`, `right backward`, `left forward`, `left backward`, `none`, `both`);
then the left. The table (docs/commissioning.md, `## commission`):

| answers (right drive, left drive) | finding | change |
|---|---|---|
| (right, fwd), (left, fwd) | correct | none |
| (right, back) or (left, back) for one drive | that wheel reversed | its direction negated |
| (left, *), (right, *) | the pair is swapped | swap the drives' ids; each direction from its answer |
| both drives on one wheel, or `both` | cross-wired or a duplicated id | stop, change nothing |
| `none` for one | dead drive, brake, wiring | stop, change nothing |

Independently of the answers, each drive's measured speed is compared with its own command: the
opposite sign is a drive-side encoder configuration error, no speed at all a drive that does not move.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

__all__ = [
    "ANSWERS",
    "Answer",
    "BlocksVerdict",
    "DriveRole",
    "Finding",
    "judge_answers",
    "judge_encoder",
    "parse_answer",
]

Wheel = Literal["right", "left"]
WHEELS: tuple[Wheel, Wheel] = ("right", "left")
ANSWERS = ("right forward", "right backward", "left forward", "left backward", "none", "both")

# A drive that moved at less than this fraction of its command did not move [-].
MIN_MOTION_FRACTION = 0.2


@dataclass(frozen=True, slots=True)
class Finding:
    """One result: `code` (stable, for --json), the configured drive it is about (or None), the text."""

    code: str
    drive: str | None
    text: str
    stop: bool = False  # the session stops here: nothing more is moved, nothing changed

    def to_json(self) -> dict[str, object]:
        return {"code": self.code, "drive": self.drive, "text": self.text, "stop": self.stop}


@dataclass(frozen=True, slots=True)
class DriveRole:
    """What the drive configured as `drive` really does: it turns physical wheel `wheel`, forward
    when commanded forward (`sign` +1) or backward (-1)."""

    drive: Wheel
    wheel: Wheel
    sign: int


@dataclass(frozen=True, slots=True)
class Answer:
    """One line of the operator: the wheel that turned and whether forward; `none`: nothing turned."""

    wheel: Wheel | Literal["none", "both"]
    forward: bool | None = None


def parse_answer(text: str) -> Answer:
    """An operator's line (case and spacing free, `fwd`/`back` accepted); ValueError otherwise."""
    words = text.strip().lower().replace("-", " ").split()
    if words in (["none"], ["nothing"]):
        return Answer("none")
    if words == ["both"]:
        return Answer("both")
    if len(words) == 2 and words[0] in WHEELS:
        way = {"forward": True, "fwd": True, "backward": False, "back": False, "reverse": False}.get(words[1])
        if way is not None:
            return Answer("right" if words[0] == "right" else "left", way)
    raise ValueError(f"expected one of: {', '.join(ANSWERS)}; got {text.strip()!r}")


@dataclass
class BlocksVerdict:
    """The findings; `roles` (one per configured drive) when the answers give a consistent mapping."""

    findings: list[Finding] = field(default_factory=list)
    roles: tuple[DriveRole, DriveRole] | None = None

    @property
    def stopped(self) -> bool:
        return any(f.stop for f in self.findings)


def judge_answers(right: Answer, left: Answer, directions: Mapping[str, int] | None = None) -> BlocksVerdict:
    """The answers for the drive configured as right and the one configured as left, to findings
    (directions: each drive's configured direction, see mapping_findings)."""
    verdict = BlocksVerdict()
    for drive, answer in (("right", right), ("left", left)):
        if answer.wheel == "none":
            verdict.findings.append(Finding(
                "dead_drive", drive, f"the {drive} drive turned no wheel: a dead drive, a brake still on, or its "
                "motor wiring (check power, the brake, the motor cable); nothing changed", stop=True))
        elif answer.wheel == "both":
            verdict.findings.append(Finding(
                "cross_wired", drive, f"the {drive} drive turned both wheels: both motors answer one command "
                "(a duplicated node id or address, or cross-wired motors); nothing changed", stop=True))
    if verdict.stopped:
        return verdict
    assert right.wheel in WHEELS and left.wheel in WHEELS
    if right.wheel == left.wheel:
        verdict.findings.append(Finding(
            "cross_wired", None, f"both drives turned the {right.wheel} wheel: cross-wired motors or a duplicated "
            "id; nothing changed", stop=True))
        return verdict
    roles = (DriveRole("right", right.wheel, 1 if right.forward else -1),
             DriveRole("left", "right" if left.wheel == "right" else "left", 1 if left.forward else -1))
    verdict.roles = roles
    verdict.findings.extend(mapping_findings(roles, directions))
    return verdict


def mapping_findings(roles: tuple[DriveRole, DriveRole],
                     directions: Mapping[str, int] | None = None) -> list[Finding]:
    """The findings a mapping means: swapped pair, reversed wheels, or all correct. A wheel is
    reversed when the direction it needs (its drive's configured direction times the sign it was
    seen turning) is not the one configured for it (`directions`: drives.<wheel>.direction; without
    them, when it turned backward): so in a swapped pair only a direction that must change is one."""
    out = []
    if roles[0].wheel != "right":
        out.append(Finding("swapped_pair", None, "the pair is swapped: the drive configured as right turns the "
                           "left wheel and the other the right wheel; swap their ids"))
    for role in roles:
        needed = role.sign if directions is None else directions[role.drive] * role.sign
        if needed != (1 if directions is None else directions[role.wheel]):
            out.append(Finding("reversed_wheel", role.wheel,
                               f"the {role.wheel} wheel turns backward when commanded forward (driven by the drive "
                               f"configured as {role.drive}): negate its direction"))
    if not out:
        out.append(Finding("wiring_ok", None, "each drive turns its own wheel, forward when told forward"))
    return out


def judge_encoder(drive: Wheel, command_rad_s: float, measured_rad_s: float) -> Finding | None:
    """The drive's own feedback against its own command, over the steady part of a spin (means,
    [rad/s]): None when it agrees; `no_motion` (stop) or `encoder_sign` (stop) otherwise."""
    if not (math.isfinite(command_rad_s) and command_rad_s != 0.0):
        raise ValueError(f"judge_encoder: the command must be finite and non-zero, got {command_rad_s}")
    if not math.isfinite(measured_rad_s) or abs(measured_rad_s) < MIN_MOTION_FRACTION * abs(command_rad_s):
        return Finding("no_motion", drive,
                       f"the {drive} drive's encoder did not move ({measured_rad_s:+.3f} rad/s for a command of "
                       f"{command_rad_s:+.3f} rad/s): a dead drive, a brake, a stalled motor or its encoder; stopped",
                       stop=True)
    if (measured_rad_s > 0.0) != (command_rad_s > 0.0):
        return Finding("encoder_sign", drive,
                       f"the {drive} drive reports {measured_rad_s:+.3f} rad/s for a command of {command_rad_s:+.3f} "
                       "rad/s: its feedback disagrees with its own command in sign (the encoder direction inside "
                       "the drive is configured against the motor); fix it in the drive, not in this config",
                       stop=True)
    return None
