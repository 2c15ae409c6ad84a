"""The heading probe through the whole stack in lock-step (`simulate`: daemon loop, ODrive driver, CAN
frames, simulated robot), judged on ground truth.

Worn right wheel (0.09 m), position-only fixes (5 Hz, 10 mm, 100 ms, capture-stamped) on the paper
diagonal. At 20 s the fixes stop and the true robot is turned by 90 deg on the spot (pushed, or the
source's frame rotated: the filter cannot know); it dead-reckons on, so the true robot drives off
the line; at 23 s the fixes return, are rejected ten times in a row: lost, the robot holds. Three
agreeing fixes re-acquire the position but carry no heading: with the probe (the default) the robot
drives 0.3 m straight, the heading comes from the fix track, the trajectory resumes and the true
robot ends on the line. With `probe_distance_m: 0` (today's re-acquisition, the filter's own heading)
the resumed trajectory drives off on the wrong heading and the filter is lost again, over and over.
"""

from __future__ import annotations

import math
import random
from pathlib import Path
from typing import Any

from wmr_drive.cli.app import simulate
from wmr_drive.config import load
from wmr_drive.core.localization import PoseFix

REPO = Path(__file__).resolve().parents[2]
DIAGONAL: dict[str, Any] = {"kind": "line", "start": [0, 0], "end": [10, 10], "speed": 0.1}
TURN_AT_S, FIXES_BACK_S = 20.0, 23.0


class TurnedRobot:
    """on_cycle: fixes of the true position (no heading) every 0.2 s, 0.1 s late, none in
    [TURN_AT_S, FIXES_BACK_S); the truth turned by 90 deg at TURN_AT_S; records the truth."""

    def __init__(self, seed: int) -> None:
        self.rng = random.Random(seed)
        self.pending: list[tuple[float, PoseFix]] = []
        self.rows: list[tuple[float, float, float, bool, str]] = []

    def __call__(self, t_s: float, core: Any, robot: Any) -> None:
        if abs(t_s - TURN_AT_S) < 1e-6:
            x, y, th = robot.truth_pose
            robot.set_pose(x, y, th + math.pi / 2)
        tx, ty, _ = robot.truth_pose
        if round(t_s * 100) % 20 == 0 and t_s > 0.0 and not TURN_AT_S <= t_s < FIXES_BACK_S:
            fix = PoseFix(tx + self.rng.gauss(0, 0.01), ty + self.rng.gauss(0, 0.01), None, t_s, 0.01, None, "test")
            self.pending.append((t_s + 0.1, fix))
        while self.pending and self.pending[0][0] <= t_s + 1e-9:
            core.submit_fix(self.pending.pop(0)[1])
        loc = core.latest_sample().localization
        self.rows.append((t_s, tx, ty, loc.probing, loc.mode))

    def cross_track_m(self, after_s: float) -> list[float]:
        """The true robot's distance from the line y = x [m] after after_s."""
        return [(y - x) / math.sqrt(2.0) for t, x, y, _, _ in self.rows if t >= after_s]


def _config(*overrides: str) -> Any:
    return load(REPO / "config" / "sim.yaml", ["localization.enabled=true", "sim.right_wheel_radius_m=0.09",
                                              *overrides])


def test_after_a_loss_with_a_turned_robot_the_probe_finds_the_heading_and_the_robot_returns_to_the_line() -> None:
    robot = TurnedRobot(seed=1)
    summary = simulate(_config(), DIAGONAL, 70.0, on_cycle=robot)
    off = robot.cross_track_m(FIXES_BACK_S)
    assert max(abs(c) for c in off) > 0.2  # the turn did drive the true robot off the line
    probing = [t for t, _, _, p, _ in robot.rows if p]
    assert probing and probing[0] > FIXES_BACK_S and probing[-1] - probing[0] < 6.0  # one probe of a few s
    loc = summary["localization"]
    assert loc["mode"] == "fused" and loc["probes"] == 1 and loc["probe_failures"] == 0 and loc["reacquired"] == 1
    late = robot.cross_track_m(55.0)
    assert math.sqrt(sum(c * c for c in late) / len(late)) < 0.01  # judged on ground truth
    assert max(abs(c) for c in late) < 0.02


def test_without_the_probe_the_resumed_robot_drives_off_and_is_lost_again() -> None:
    robot = TurnedRobot(seed=1)
    summary = simulate(_config("localization.probe_distance_m=0"), DIAGONAL, 45.0, on_cycle=robot)
    loc = summary["localization"]
    assert loc["probes"] == 0 and loc["reacquired"] >= 3  # re-acquired, drove off, lost again, ...
    lost_after = [t for t, _, _, _, mode in robot.rows if mode == "lost" and t > 30.0]
    assert lost_after  # still losing itself 7 s after the fixes came back
