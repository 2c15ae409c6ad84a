"""Telemetry payloads and command validation (no network)."""

from __future__ import annotations

import msgspec
import pytest

from wmr_drive.runtime.api import CycleSample, StatusSnapshot
from wmr_drive.telemetry import schema


def _sample() -> CycleSample:
    return CycleSample(
        seq=42, t_s=0.42, wall_time_s=1_700_000_000.5, x_m=1.0, y_m=2.0, theta_rad=0.5, v_m_s=0.3,
        omega_rad_s=-0.2, x_ref_m=1.1, y_ref_m=2.05, theta_ref_rad=0.52, v_ref_m_s=0.25, omega_ref_rad_s=-0.1,
        along_track_m=0.1,
        cross_track_m=0.05, distance_m=0.112, heading_rad=0.02, right_cmd_rad_s=3.0, right_rad_s=2.9,
        right_angle_rad=10.0, left_cmd_rad_s=2.5, left_rad_s=2.4, left_angle_rad=9.0, state="TRACKING",
    )


def test_pose_errors_and_wheels_carry_the_cycle_values_under_unit_named_keys() -> None:
    s = _sample()
    assert msgspec.to_builtins(schema.pose_of(s)) == {
        "t": 1_700_000_000.5, "seq": 42, "x_m": 1.0, "y_m": 2.0, "theta_rad": 0.5, "v_m_s": 0.3, "omega_rad_s": -0.2,
    }
    assert msgspec.to_builtins(schema.errors_of(s)) == {
        "t": 1_700_000_000.5, "seq": 42, "along_track_m": 0.1, "cross_track_m": 0.05, "distance_m": 0.112,
        "heading_rad": 0.02, "x_ref_m": 1.1, "y_ref_m": 2.05, "theta_ref_rad": 0.52,
        "v_ref_m_s": 0.25, "omega_ref_rad_s": -0.1,
    }
    assert msgspec.to_builtins(schema.wheels_of(s)) == {
        "t": 1_700_000_000.5, "seq": 42,
        "right": {"cmd_rad_s": 3.0, "rad_s": 2.9, "angle_rad": 10.0},
        "left": {"cmd_rad_s": 2.5, "rad_s": 2.4, "angle_rad": 9.0},
    }


def test_status_adds_the_telemetry_counters_to_the_daemons() -> None:
    snap = StatusSnapshot(state="IDLE", fault=None, controller="kanayama", trajectory=None,
                          loop={"rate_hz": 100.0}, drives={}, counters={"bad_frames": 3})
    status = schema.status_of(snap, 5.0, 7, {"rejected_commands": 2, "telemetry_dropped": 1})
    assert status.counters == {"bad_frames": 3, "rejected_commands": 2, "telemetry_dropped": 1}
    assert (status.t, status.seq, status.state) == (5.0, 7, "IDLE")


def test_a_valid_pose_command_decodes_to_its_values() -> None:
    cmd = schema.decode_command(b'{"x_m": 1, "y_m": -2.5, "theta_rad": 3.0}', schema.PoseCommand)
    assert (cmd.x_m, cmd.y_m, cmd.theta_rad) == (1.0, -2.5, 3.0)  # an int is taken as float


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (b'{"x_m": NaN, "y_m": 0, "theta_rad": 0}', "not valid JSON"),  # json.loads would accept NaN
        (b'{"x_m": Infinity, "y_m": 0, "theta_rad": 0}', "not valid JSON"),
        (b'{"x_m": 1e999, "y_m": 0, "theta_rad": 0}', "out of range"),  # would parse to inf
        (b'{"x_m": 2e6, "y_m": 0, "theta_rad": 0}', "<= 1000000.0"),
        (b'{"x_m": 0, "y_m": 0}', "missing required field `theta_rad`"),
        (b'{"x_m": 0, "y_m": 0, "theta_rad": 0, "extra": 1}', "unknown field `extra`"),
        (b'{"x_m": true, "y_m": 0, "theta_rad": 0}', "Expected `float`, got `bool`"),
        (b"[1, 2, 3]", "Expected `object`, got `array`"),
        (b"", "empty"),
        (b"\xff\xfe", "not valid JSON"),
    ],
)
def test_a_bad_pose_command_is_rejected_with_the_reason(payload: bytes, reason: str) -> None:
    with pytest.raises(schema.RejectedCommand) as info:
        schema.decode_command(payload, schema.PoseCommand)
    assert reason in str(info.value)


def test_argument_free_commands_accept_nothing_or_an_empty_object_only() -> None:
    assert schema.decode_command(None, schema.Empty, allow_empty=True) == schema.Empty()
    assert schema.decode_command(b"  {} ", schema.Empty, allow_empty=True) == schema.Empty()
    with pytest.raises(schema.RejectedCommand, match="unknown field `force`"):
        schema.decode_command(b'{"force": true}', schema.Empty, allow_empty=True)


def test_a_payload_over_one_mebibyte_is_rejected_before_parsing() -> None:
    limit = 1 << 20  # 1 MiB
    at_limit = b"{" + b" " * (limit - 2) + b"}"  # exactly 1 MiB of valid JSON: accepted
    assert schema.decode_command(at_limit, schema.Empty) == schema.Empty()
    with pytest.raises(schema.RejectedCommand, match="1048577 bytes"):
        schema.decode_command(at_limit + b" ", schema.Empty)


def test_a_trajectory_must_be_an_object_of_known_kind_with_finite_numbers() -> None:
    spec = schema.decode_trajectory(b'{"kind": "waypoints", "points": [[0, 0], [1.5, 2]], "speed": 0.2}')
    assert spec == {"kind": "waypoints", "points": [[0, 0], [1.5, 2]], "speed": 0.2}
    for bad, reason in [
        (b'{"kind": "teleport"}', "`kind` must be one of"),
        (b'{"speed": 0.2}', "`kind` must be one of"),
        (b'"line"', "expected a JSON object, got str"),
        (b'{"kind": "line", "end": [1, NaN]}', "not valid JSON"),
        (b'{"kind": "line", "deep": ' + b"[" * 40 + b"]" * 40 + b"}", "nesting deeper than 32"),
    ]:
        with pytest.raises(schema.RejectedCommand) as info:
            schema.decode_trajectory(bad)
        assert reason in str(info.value), (bad, str(info.value))


def test_cmd_vel_needs_both_finite_speeds_and_nothing_else() -> None:
    cmd = schema.decode_command(b'{"v_m_s": 0.5, "omega_rad_s": -1}', schema.CmdVel)
    assert (cmd.v_m_s, cmd.omega_rad_s) == (0.5, -1.0)
    for bad in (b'{"v_m_s": 0.5}', b'{"v_m_s": 0.5, "omega_rad_s": 0, "vy": 0}', b'{"v_m_s": 1e4, "omega_rad_s": 0}'):
        with pytest.raises(schema.RejectedCommand):
            schema.decode_command(bad, schema.CmdVel)


def test_replies_are_ok_true_with_the_daemons_fields_or_ok_false_with_the_error() -> None:
    assert msgspec.json.decode(schema.ok_reply({"state": "IDLE", "ok": False})) == {"ok": True, "state": "IDLE"}
    assert msgspec.json.decode(schema.ok_reply(None)) == {"ok": True}
    assert msgspec.json.decode(schema.error_reply("bad")) == {"ok": False, "error": "bad"}
