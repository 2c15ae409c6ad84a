"""commission on blocks: every row of the answers table, the encoder check, and the changes they give."""

from __future__ import annotations

import pytest

from wmr_drive.tools.commission.changes import apply_changes, gear_changes, track_change, wiring_changes
from wmr_drive.tools.commission.findings import (
    Answer,
    DriveRole,
    judge_answers,
    judge_encoder,
    parse_answer,
)

ODRIVE = {"right": {"type": "odrive", "node_id": 0, "direction": 1, "gear_ratio": 1.0},
          "left": {"type": "odrive", "node_id": 1, "direction": -1, "gear_ratio": 1.0}}
ROBOCLAW = {"right": {"type": "roboclaw", "port": "/dev/ttyACM0", "address": 0x80, "channel": "M1", "direction": 1},
            "left": {"type": "roboclaw", "port": "/dev/ttyACM0", "address": 0x80, "channel": "M2", "direction": -1}}


def codes(right: str, left: str) -> list[str]:
    return [f.code for f in judge_answers(parse_answer(right), parse_answer(left)).findings]


@pytest.mark.parametrize(("text", "answer"), [
    ("right forward", Answer("right", True)), ("  Left   Backward ", Answer("left", False)),
    ("right fwd", Answer("right", True)), ("left back", Answer("left", False)),
    ("none", Answer("none")), ("BOTH", Answer("both")),
])
def test_answers_are_parsed(text: str, answer: Answer) -> None:
    assert parse_answer(text) == answer


@pytest.mark.parametrize("text", ["", "forward", "right", "up left", "right forward please"])
def test_anything_else_is_refused_with_the_choices(text: str) -> None:
    with pytest.raises(ValueError, match="right forward, right backward"):
        parse_answer(text)


def test_correct_wiring_changes_nothing() -> None:
    verdict = judge_answers(Answer("right", True), Answer("left", True))
    assert [f.code for f in verdict.findings] == ["wiring_ok"] and not verdict.stopped
    assert verdict.roles is not None and wiring_changes(verdict.roles, ODRIVE) == {}


def test_a_reversed_right_wheel_negates_its_direction_only() -> None:
    verdict = judge_answers(Answer("right", False), Answer("left", True))
    assert [(f.code, f.drive) for f in verdict.findings] == [("reversed_wheel", "right")]
    assert verdict.roles is not None and wiring_changes(verdict.roles, ODRIVE) == {"drives.right.direction": -1}


def test_a_reversed_left_wheel() -> None:
    verdict = judge_answers(Answer("right", True), Answer("left", False))
    assert verdict.roles is not None and wiring_changes(verdict.roles, ODRIVE) == {"drives.left.direction": 1}


def test_a_swapped_pair_swaps_the_ids_and_takes_each_direction_from_its_answer() -> None:
    verdict = judge_answers(Answer("left", True), Answer("right", True))
    assert [f.code for f in verdict.findings] == ["swapped_pair"]
    assert verdict.roles is not None
    # the left drive (direction -1) rolls the right wheel forward: the right wheel keeps -1 from it
    assert wiring_changes(verdict.roles, ODRIVE) == {"drives.right.node_id": 1, "drives.left.node_id": 0,
                                                     "drives.right.direction": -1, "drives.left.direction": 1}


def test_a_swapped_pair_with_one_reversed() -> None:
    verdict = judge_answers(Answer("left", False), Answer("right", True))
    assert sorted(f.code for f in verdict.findings) == ["reversed_wheel", "swapped_pair"]
    assert verdict.roles is not None
    assert wiring_changes(verdict.roles, ODRIVE) == {"drives.right.node_id": 1, "drives.left.node_id": 0,
                                                     "drives.right.direction": -1}


def test_in_a_swapped_pair_only_a_direction_that_must_change_is_a_reversed_wheel() -> None:
    directions = {"right": 1, "left": -1}
    # the right drive (+1) rolls the left wheel backward, the left drive (-1) the right wheel backward:
    # each wheel needs the direction it already has
    verdict = judge_answers(Answer("left", False), Answer("right", False), directions)
    assert [f.code for f in verdict.findings] == ["swapped_pair"]
    verdict = judge_answers(Answer("left", True), Answer("right", True), directions)
    assert sorted((f.code, f.drive) for f in verdict.findings) == [
        ("reversed_wheel", "left"), ("reversed_wheel", "right"), ("swapped_pair", None)]
    assert verdict.roles is not None and wiring_changes(verdict.roles, ODRIVE) == {
        "drives.right.node_id": 1, "drives.left.node_id": 0, "drives.right.direction": -1, "drives.left.direction": 1}


def test_a_swapped_roboclaw_pair_swaps_the_channels() -> None:
    verdict = judge_answers(Answer("left", True), Answer("right", False))
    assert verdict.roles is not None
    # the left drive (-1) turns the right wheel backward: +1 there, as configured already
    assert wiring_changes(verdict.roles, ROBOCLAW) == {"drives.right.channel": "M2", "drives.left.channel": "M1",
                                                       "drives.left.direction": 1}


@pytest.mark.parametrize(("right", "left"), [("right forward", "right backward"), ("left forward", "left forward")])
def test_both_drives_on_one_wheel_stop_and_change_nothing(right: str, left: str) -> None:
    verdict = judge_answers(parse_answer(right), parse_answer(left))
    assert [f.code for f in verdict.findings] == ["cross_wired"] and verdict.stopped and verdict.roles is None


@pytest.mark.parametrize(("right", "left", "code", "drive"), [
    ("none", "left forward", "dead_drive", "right"), ("right forward", "none", "dead_drive", "left"),
    ("both", "left forward", "cross_wired", "right"),
])
def test_none_or_both_stop(right: str, left: str, code: str, drive: str) -> None:
    verdict = judge_answers(parse_answer(right), parse_answer(left))
    assert [(f.code, f.drive) for f in verdict.findings] == [(code, drive)]
    assert verdict.stopped and verdict.roles is None


def test_the_encoder_check() -> None:
    assert judge_encoder("right", 1.0, 0.97) is None
    assert judge_encoder("left", -1.0, -0.9) is None
    sign = judge_encoder("right", 1.0, -0.98)
    assert sign is not None and sign.code == "encoder_sign" and sign.stop
    still = judge_encoder("left", 1.0, 0.05)
    assert still is not None and still.code == "no_motion" and still.stop
    with pytest.raises(ValueError):
        judge_encoder("left", 0.0, 0.0)


def test_gear_changes_correct_the_wheel_the_drive_turns() -> None:
    roles = (DriveRole("right", "left", 1), DriveRole("left", "right", -1))
    robot = {"right_radius_multiplier": 1.0, "left_radius_multiplier": 1.0}
    # the right drive's wheel (the left one) travels 1/1.08 of its command: 8 % more gear there
    assert gear_changes({"right": 1 / 1.08, "left": 1.002}, roles, ODRIVE, robot) == {"drives.left.gear_ratio": 1.08}
    with pytest.raises(ValueError):
        gear_changes({"right": 0.0, "left": 1.0}, roles, ODRIVE, robot)


def test_track_change_only_beyond_noise() -> None:
    assert track_change(0.321, {"track_half_width_m": 0.32}) == {}
    assert track_change(0.34, {"track_half_width_m": 0.32}) == {"robot.track_half_width_m": 0.34}


def test_apply_changes_sets_dotted_keys_on_a_copy() -> None:
    doc = {"drives": {"right": {"node_id": 0}, "left": {"node_id": 1}}, "robot": {"track_half_width_m": 0.3}}
    out = apply_changes(doc, {"drives.right.node_id": 1, "drives.left.node_id": 0, "robot.track_half_width_m": 0.31})
    assert out == {"drives": {"right": {"node_id": 1}, "left": {"node_id": 0}}, "robot": {"track_half_width_m": 0.31}}
    assert doc["drives"]["right"]["node_id"] == 0
    assert apply_changes(doc, {"sim.x": 1})["sim"] == {"x": 1}  # a section the document lacks is made
    with pytest.raises(KeyError, match=r"drives\.right\.node_id"):
        apply_changes(doc, {"drives.right.node_id.x": 1})


def test_the_bus_voltage_line_says_what_the_drive_reported() -> None:
    from wmr_drive.tools.commission.command import bus_voltage_text

    assert bus_voltage_text(True, 24.04) == "bus 24.0 V"
    assert "LOW" in bus_voltage_text(True, 9.5) and "LOW" not in bus_voltage_text(True, 12.0)
    assert "no answer" in bus_voltage_text(True, None)
    assert "not reported" in bus_voltage_text(False, None)
