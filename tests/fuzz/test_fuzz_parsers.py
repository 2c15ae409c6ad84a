"""Every parser on arbitrary input: only its documented error, never a non-finite value downstream.

- the socketcand hub protocol (message splitting, `send` parsing): `ValueError` only;
- command payloads (telemetry/schema): `RejectedCommand` only;
- trajectories: `TrajectoryError` only, and every trajectory that parses and builds samples
  finite references (the source of every tracking setpoint);
- configs (a YAML file, `key=value` overrides, a mapping): `ConfigError` only.
"""

from __future__ import annotations

import contextlib
import json
import math
from pathlib import Path
from typing import Any

import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from sim_bus.socketcand import Garbage, Message, parse_send, split_messages
from tests.fuzz.helpers import FUZZ_DEPTHS, fuzz
from wmr_drive.config import ConfigError, apply_overrides, from_mapping, load
from wmr_drive.runtime.trajectory_specs import KINDS, TrajectoryError, parse_trajectory
from wmr_drive.telemetry.schema import CmdVel, Empty, PoseCommand, RejectedCommand, decode_command, decode_trajectory

REPO = Path(__file__).resolve().parents[2]

NUMBERS = st.one_of(st.integers(-(10**7), 10**7), st.floats(allow_nan=True, allow_infinity=True),
                    st.floats(-20.0, 20.0))
JSON = st.recursive(
    st.one_of(st.none(), st.booleans(), NUMBERS, st.text(max_size=8)),
    lambda inner: st.one_of(st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=8), inner, max_size=5)),
    max_leaves=20,
)
POINT = st.lists(NUMBERS, min_size=0, max_size=4)
TRAJECTORY_FIELDS = {
    "start": POINT, "end": POINT, "speed": NUMBERS, "radius": NUMBERS, "centre": POINT,
    "direction": st.sampled_from(["ccw", "cw", "up", ""]), "turns": NUMBERS,
    "points": st.lists(POINT, max_size=6), "pose": POINT, "extra": JSON,
}


@st.composite
def trajectory_like(draw: st.DrawFn) -> dict[str, Any]:
    """Mostly well-formed-looking mappings (a known kind, its usual fields), with anything in them."""
    spec: dict[str, Any] = {"kind": draw(st.one_of(st.sampled_from(KINDS), st.text(max_size=6)))}
    for name in draw(st.lists(st.sampled_from(sorted(TRAJECTORY_FIELDS)), unique=True, max_size=5)):
        spec[name] = draw(TRAJECTORY_FIELDS[name])
    return spec


# ------------------------------------------------------------------------ socketcand
@pytest.mark.parametrize("examples", FUZZ_DEPTHS)
def test_the_hub_protocol_splits_any_text_and_parses_sends_raising_only_value_error(examples: int) -> None:
    token = st.one_of(st.text(alphabet="0123456789abcdefABCDEFxyz", max_size=9), st.text(max_size=4))

    @given(st.text(max_size=200), st.lists(token, max_size=12))
    def prop(text: str, tokens: list[str]) -> None:
        messages, rest = split_messages(text)
        assert all(isinstance(m, Message | Garbage) for m in messages)
        assert rest == "" or rest.startswith("<")
        for m in [*messages, Message(["send", *tokens])]:
            if isinstance(m, Message) and m.tokens[:1] == ["send"]:
                try:
                    msg = parse_send(m.tokens[1:])
                except ValueError:
                    continue
                assert 0 <= msg.arbitration_id <= 0x1FFFFFFF and len(msg.data) <= 8

    fuzz(prop, examples)


# ------------------------------------------------------------------------ commands
@pytest.mark.parametrize("examples", FUZZ_DEPTHS)
def test_command_payloads_are_rejected_only_with_rejected_command_and_accepted_ones_are_finite(examples: int) -> None:
    payloads = st.one_of(st.binary(max_size=80), JSON.map(lambda v: json.dumps(v).encode()),
                         st.fixed_dictionaries({"v_m_s": NUMBERS, "omega_rad_s": NUMBERS}).map(
                             lambda v: json.dumps(v).encode()))

    @given(payloads)
    def prop(payload: bytes) -> None:
        for kind in (Empty, PoseCommand, CmdVel):
            try:
                value = decode_command(payload, kind, allow_empty=kind is Empty)
            except RejectedCommand:
                continue
            for field in getattr(value, "__struct_fields__", ()):
                assert math.isfinite(getattr(value, field))
        with contextlib.suppress(RejectedCommand):
            decode_trajectory(payload)

    fuzz(prop, examples)


@pytest.mark.parametrize("examples", FUZZ_DEPTHS)
def test_trajectories_raise_only_trajectory_error_and_sample_finite_references(examples: int) -> None:
    @given(trajectory_like(), st.tuples(st.floats(-100, 100), st.floats(-100, 100), st.floats(-10, 10)),
           st.lists(st.floats(-1.0, 1e4), min_size=1, max_size=5))
    @example({"kind": "hold"}, (0.0, 0.0, 0.0), [-1.0])  # found by the long run: a hold sampled before its start
    def prop(mapping: dict[str, Any], pose: tuple[float, float, float], times: list[float]) -> None:
        try:
            spec = parse_trajectory(mapping, max_speed_m_s=1.5, max_angular_speed_rad_s=6.0)
            trajectory = spec.build(pose)
        except TrajectoryError:
            return
        for t_s in [*times, trajectory.duration_s, math.nan]:
            ref = trajectory.sample(t_s)
            assert all(math.isfinite(v) for v in (ref.x_m, ref.y_m, ref.theta_rad, ref.v_m_s, ref.omega_rad_s))

    fuzz(prop, examples)


# ------------------------------------------------------------------------ configs
@pytest.mark.parametrize("examples", FUZZ_DEPTHS)
def test_config_files_and_overrides_raise_only_config_error(examples: int, tmp_path_factory: pytest.TempPathFactory,
                                                           ) -> None:
    base = (REPO / "config" / "sim.yaml").read_text()
    sections = ["robot", "control", "limits", "safety", "drives", "drives.right", "sim", "sim.faults", "telemetry"]
    names = st.text("abcdefghijklmnopqrstuvwxyz_", max_size=12)
    keys = st.builds(lambda s, k: f"{s}.{k}", st.sampled_from(sections), names)
    override = st.one_of(st.text(max_size=30), st.builds(lambda k, v: f"{k}={v}", keys, st.text(max_size=20)))
    folder = tmp_path_factory.mktemp("fuzz-config")

    @given(st.one_of(st.text(max_size=300), st.just(base)), st.lists(override, max_size=4))
    def prop(text: str, overrides: list[str]) -> None:
        path = folder / "robot.yaml"
        path.write_text(text, encoding="utf-8")
        with contextlib.suppress(ConfigError):
            load(path, overrides)

    fuzz(prop, examples)


@pytest.mark.parametrize("examples", FUZZ_DEPTHS)
def test_config_mappings_raise_only_config_error(examples: int) -> None:
    section = st.dictionaries(st.sampled_from(["id", "rate_hz", "controller", "gains", "feedback_timeout_s",
                                               "right", "left", "type", "node_id", "port", "faults", "x"]),
                              JSON, max_size=4)
    mapping = st.dictionaries(st.sampled_from(["robot", "control", "limits", "safety", "bus", "drives", "sim",
                                               "telemetry", "other"]), st.one_of(section, JSON), max_size=5)

    @given(mapping, st.lists(st.text(max_size=20), max_size=3))
    def prop(raw: dict[str, Any], overrides: list[str]) -> None:
        with contextlib.suppress(ConfigError):
            from_mapping(apply_overrides(dict(raw), overrides))

    fuzz(prop, examples)
