"""The docs' generated references and examples against the code (docs/building-docs.md, "What the tests check").

Every config key, CLI option and payload field has a description; every `wmr-drive` command and
flag a page names exists; every example config the docs show passes `check-config`; the reference
pages render what the code has.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import msgspec
import msgspec.inspect as mi
import pytest

from wmr_drive.cli.main import build_parser, main
from wmr_drive.config import Config
from wmr_drive.config.base import DriveSection, Section, doc
from wmr_drive.runtime.trajectory_specs import parse_trajectory
from wmr_drive.telemetry.schema import KEY_SPACE, decode_command, decode_trajectory
from wmr_drive.tools.docs_ref import can_ref, cli_ref, config_ref, examples, zenoh_ref
from wmr_drive.tools.docs_ref.schema_walk import rows, walk
from wmr_drive.tools.docs_ref.units import unit_of

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"


def _pages() -> list[Path]:
    """The hand-written pages (docs/*.md) and the README, which the site links to."""
    return [*sorted(DOCS.glob("*.md")), ROOT / "README.md"]


# --- every key, flag and field has a description -------------------------------------------


def test_every_config_key_has_a_description() -> None:
    assert config_ref.undocumented() == []


def test_every_cli_option_has_a_help_text() -> None:
    assert cli_ref.undocumented() == []


def test_every_payload_field_has_a_description() -> None:
    assert zenoh_ref.undocumented() == []


class _Inner(Section, frozen=True):
    documented: Annotated[int, doc("has one")] = 0
    bare: int = 0


class _Outer(Section, frozen=True):
    inner: Annotated[_Inner, doc("a section")] = _Inner()
    maybe: Annotated[float, msgspec.Meta(ge=0.0)] | None = None


def test_a_field_without_a_description_is_found_at_any_depth() -> None:
    found = [r.path for path, struct in walk(_Outer) for r in rows(struct, path) if not r.description]
    assert found == ["maybe", "inner.bare"]


# A config in the shapes of the real one: a tagged drive union on a pair of wheels alike
# (`drives.<wheel>`), an optional section, a list of sections, three levels down.
class _Leaf(Section, frozen=True):
    documented: Annotated[int, doc("has one")] = 0
    bare_leaf: int = 0


class _Mid(Section, frozen=True):
    leaves: Annotated[list[_Leaf], doc("a list of sections")] = msgspec.field(default_factory=list)
    bare_mid: Annotated[float, msgspec.Meta(ge=0.0)] = 0.0  # bounds, but no description


class _DriveA(DriveSection, frozen=True, tag="a", tag_field="type"):
    node_id: Annotated[int, doc("has one")] = 0
    bare_a: str | None = None


class _DriveB(DriveSection, frozen=True, tag="b", tag_field="type"):
    bare_b: int = 0


class _Pair(Section, frozen=True):
    right: Annotated[_DriveA | _DriveB, doc("the right one")] = _DriveA()
    left: Annotated[_DriveA | _DriveB, doc("the left one")] = _DriveA()


class _Root(Section, frozen=True):
    drives: Annotated[_Pair, doc("two wheels")] = _Pair()
    sim: Annotated[_Mid | None, doc("optional")] = None
    bare_top: bool = False


def test_the_config_check_finds_a_field_without_a_description_in_every_shape(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(config_ref, "Config", _Root)
    assert config_ref.undocumented() == [
        "bare_top", "drives.<wheel>.bare_a", "drives.<wheel>.bare_b", "sim.bare_mid", "sim.leaves.bare_leaf"]


def test_no_type_alias_of_the_config_carries_a_description() -> None:
    assert config_ref.described_aliases() == []


def test_a_type_alias_with_a_description_is_found() -> None:
    described = Annotated[float, msgspec.Meta(ge=0.0, description="s")]
    namespace = {"Plain": Annotated[float, msgspec.Meta(ge=0.0)], "Described": described,
                 "Optional": described | None, "Number": float, "Config": Config}
    assert config_ref.aliases_with_description(namespace) == ["Described", "Optional"]


def test_an_option_without_help_is_found(monkeypatch: pytest.MonkeyPatch) -> None:
    parser = build_parser()
    run = cli_ref.sub_parsers(parser)["run"]
    run.add_argument("--undocumented-flag")
    monkeypatch.setattr(cli_ref, "build_parser", lambda: parser)
    assert cli_ref.undocumented() == ["wmr-drive run --undocumented-flag"]


# --- the docs name only commands and flags that exist ---------------------------------------


def test_every_wmr_drive_command_and_flag_in_the_docs_exists() -> None:
    parser = build_parser()
    lines = [(page.name, line) for page in _pages() for line in examples.shell_commands(page.read_text("utf-8"))]
    assert len(lines) > 20  # the pages do show commands: the scan below reads them
    problems = [f"{name}: {p}" for name, line in lines for p in examples.check_command(line, parser)]
    assert problems == []


def test_a_removed_flag_or_command_named_by_a_page_is_reported() -> None:
    parser = build_parser()
    page = "Run it:\n\n```sh\n$ wmr-drive simulate --config x.yaml \\\n  --no-such-flag 3\n```\n" \
           "and `wmr-drive calibrate --config r.yaml umbmark --live --gone`, or `wmr-drive frobnicate`.\n"
    lines = examples.shell_commands(page)
    assert len(lines) == 3
    problems = [p for line in lines for p in examples.check_command(line, parser)]
    assert len(problems) == 3
    assert "`wmr-drive simulate` has no option --no-such-flag" in problems[0]
    assert "`wmr-drive calibrate umbmark` has no option --gone" in problems[1]
    assert "has no command 'frobnicate'" in problems[2]


def test_values_and_positionals_are_not_taken_for_commands() -> None:
    parser = build_parser()
    for line in ("wmr-drive send robot1 cmd_vel 0.1 0", "wmr-drive check-config config/sim.yaml --set a.b=1",
                 "wmr-drive calibrate --config robot.yaml --set 'sim.pose_fixes={...}' fixes --live",
                 "wmr-drive COMMAND --help"):
        assert examples.check_command(line, parser) == [], line


# --- the example configs shown pass check-config --------------------------------------------


def test_every_shipped_config_is_on_the_examples_page_and_passes_check_config(
        capsys: pytest.CaptureFixture[str]) -> None:
    shown = set()
    for page in sorted(DOCS.glob("*.md")):
        for rel in examples.included_files(page.read_text("utf-8")):
            path = (page.parent / rel).resolve()
            if path.suffix == ".yaml" and path.parent == ROOT / "config":
                shown.add(path.name)
                assert main(["check-config", str(path)]) == 0, rel
                assert capsys.readouterr().out.strip().endswith(": OK")
    assert shown == {p.name for p in (ROOT / "config").glob("*.yaml")}


def test_every_yaml_block_that_is_a_robot_config_passes_check_config(tmp_path: Path) -> None:
    sections = set(Config.__struct_fields__)
    for page in _pages():
        for info, body in examples.fenced_blocks(page.read_text("utf-8")):
            if info != "yaml":
                continue
            raw = __import__("yaml").safe_load(body)
            if isinstance(raw, dict) and raw and set(raw) <= sections:
                f = tmp_path / "example.yaml"
                f.write_text(body, encoding="utf-8")
                assert main(["check-config", str(f)]) == 0, f"{page.name}: {body[:80]}"


# --- the pages render what the code has -----------------------------------------------------


def test_the_config_reference_lists_every_key_with_its_unit_and_bounds() -> None:
    text = config_ref.render()
    assert "`robot.wheel_radius_m` (float, m)\n: default `0.11`; > 0.0, ≤ 100.0. Nominal R" in text
    assert "## `drives.<wheel>` with `type: odrive`" in text and "## `drives.<wheel>` with `type: roboclaw`" in text
    assert "`drives.<wheel>.node_id` (int)\n: required; ≥ 0, ≤ 63. The axis' CANSimple node id" in text  # odrive
    for _, _, section in config_ref.config_rows():
        for r in section:
            assert f"`{r.path}`" in text


def test_the_cli_reference_lists_every_command_and_flag() -> None:
    text = cli_ref.render()
    for command, flag in cli_ref.flags():
        assert f"`{command}`" in text and f"`{flag}`" in text
    assert "## `wmr-drive calibrate`" in text and "### `wmr-drive calibrate umbmark`" in text


def test_the_zenoh_reference_lists_every_key_and_payload_field() -> None:
    text = zenoh_ref.render()
    for key in KEY_SPACE:
        assert f"`P/{key.suffix}`" in text
    assert "| `x_m` | float | m |" in text and "| `t` | float | s |" in text


def test_the_frame_reference_names_what_each_driver_sends() -> None:
    text = can_ref.render()
    assert "| `0x0D` | Set_Input_Vel | 8 | sends |" in text
    assert "| `0x09` | Get_Encoder_Estimates | 8 | accepts |" in text
    assert "`COB_SDO_RX` | `0x600`" in text and "| `CMD_DRIVE_M1M2_SPEED` | 37 |" in text
    assert all(c for _, _, c in can_ref.constants(can_ref.roboclaw_protocol, "CMD_")), "a command without comment"


@pytest.mark.parametrize(("name", "unit"), [("wheel_radius_m", "m"), ("rate_hz", "Hz"), ("v_m_s", "m/s"),
                                            ("wheel_accel_rad_s2", "rad/s²"), ("omega_rad_s", "rad/s"),
                                            ("heartbeat_ms", "ms"), ("current_limit_a", "A"), ("seed", "")])
def test_units_come_from_the_names(name: str, unit: str) -> None:
    assert unit_of(name) == unit


def test_the_state_machine_picture_has_every_state_and_transition() -> None:
    from wmr_drive.core.state_machine_types import State
    from wmr_drive.core.state_transitions import TRANSITIONS, allowed
    from wmr_drive.tools.docs_ref import state_ref

    picture, page = state_ref.svg(), state_ref.render()
    for state in State:
        assert f">{state.value}</text>" in picture and f"`{state.value}`" in page
    drawn = {n for _, _, numbers in state_ref.edges() for n in numbers}
    assert drawn == set(range(1, len(TRANSITIONS) + 1))  # every row of the table has an arrow
    assert picture.count("marker-end=") == len(state_ref.edges())
    assert not allowed(State.STOPPING, State.IDLE) and not allowed(State.FAULT, State.TRACKING)
    assert allowed(State.FAULT, State.IDLE) and allowed(State.TRACKING, State.FAULT)


def _json_examples(body: str) -> list[Any]:
    """A JSON block's values: one document, or one per line (JSON lines)."""
    try:
        return [json.loads(body)]
    except json.JSONDecodeError:
        return [json.loads(line) for line in body.splitlines() if line.strip()]


def test_every_json_example_decodes_as_its_payload_or_trajectory() -> None:
    """A JSON example with a trajectory `kind` is a valid trajectory; one whose keys are a payload's
    (all its required fields, no others) decodes as that payload."""
    payloads = []
    for key in KEY_SPACE:
        if isinstance(key.payload, type):
            info = mi.type_info(key.payload)
            assert isinstance(info, mi.StructType)
            payloads.append((key.payload, {f.encode_name for f in info.fields},
                             {f.encode_name for f in info.fields if f.required}))
    checked = 0
    for page in _pages():
        for info_string, body in examples.fenced_blocks(page.read_text("utf-8")):
            if info_string != "json":
                continue
            for value in _json_examples(body):
                if not isinstance(value, dict):
                    continue
                if "kind" in value:
                    parse_trajectory(decode_trajectory(json.dumps(value).encode()))
                    checked += 1
                for cls, fields, required in payloads:
                    if required and required <= value.keys() <= fields:
                        decode_command(json.dumps(value).encode(), cls)  # RejectedCommand names what is wrong
                        checked += 1
    assert checked >= 2  # localization.md's fix, controllers.md's trajectories


def test_angle_brackets_of_the_code_stay_text_outside_code_spans() -> None:
    from wmr_drive.tools.docs_ref.markdown import cell, prose

    assert prose("on <prefix>/fix, `wmr/<robot.id>` kept") == "on \\<prefix>/fix, `wmr/<robot.id>` kept"
    assert cell("a | <b>") == "a \\| \\<b>"
