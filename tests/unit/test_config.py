"""Config schema: defaults, shipped examples, and errors that name file, key path and expectation."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from wmr_drive.config import Config, ConfigError, apply_overrides, from_mapping, load, to_builtins

REPO = Path(__file__).resolve().parents[2]


def test_empty_mapping_gives_the_documented_defaults() -> None:
    cfg = from_mapping({})
    assert cfg.robot.wheel_radius_m == 0.11  # paper Table I
    assert cfg.robot.track_half_width_m == 0.32  # paper Table I
    assert cfg.control.rate_hz == 100.0
    assert cfg.safety.feedback_timeout_s == 0.05
    assert cfg.safety.cmd_vel_timeout_s == 0.5
    assert cfg.telemetry.zenoh["scouting/multicast/enabled"] is False
    assert cfg.telemetry.prefix(cfg.robot.id) == "wmr/wmr1"
    # Issue 16: the proposed controller by default, its feed-forward left to the controller, and
    # the reference acceleration of speed profiles and cmd/stop.
    assert (cfg.control.controller, cfg.control.feedforward) == ("proposed", None)
    assert cfg.limits.linear_accel_m_s2 == 0.5


def test_every_shipped_config_runs_the_proposed_controller_with_its_default_feedforward() -> None:
    for path in sorted((REPO / "config").glob("*.yaml")):
        cfg = load(path)
        assert (cfg.control.controller, cfg.control.feedforward) == ("proposed", None), path.name
    cfg = load(REPO / "config" / "sim.yaml", ["control.gains={Kn: 0}", "limits.linear_accel_m_s2=1000"])
    assert cfg.control.gains.Kn == 0.0 and cfg.limits.linear_accel_m_s2 == 1000.0
    with pytest.raises(ConfigError, match=r"limits\.linear_accel_m_s2"):
        load(REPO / "config" / "sim.yaml", ["limits.linear_accel_m_s2=0"])


@pytest.mark.parametrize("path", sorted((REPO / "config").glob("*.yaml")), ids=lambda p: p.name)
def test_every_shipped_example_config_is_valid(path: Path) -> None:
    cfg = load(path)
    assert isinstance(cfg, Config)
    # Shipped configs talk to loopback only and never scout by multicast.
    assert cfg.telemetry.zenoh.get("scouting/multicast/enabled") is False
    for endpoint in cfg.telemetry.zenoh.get("listen/endpoints", []):
        assert endpoint.startswith("tcp/127.0.0.1:")


@pytest.mark.parametrize(
    ("raw", "path_text", "expected_text"),
    [
        ({"robot": {"wheel_radius_m": -0.1}}, "robot.wheel_radius_m", "> 0.0, got -0.1"),
        ({"robot": {"wheel_radius_m": "big"}}, "robot.wheel_radius_m", "Expected `float`, got `str`"),
        ({"robot": {"colour": "red"}}, "robot", "unknown field `colour`"),
        ({"control": {"controller": "pid"}}, "control.controller", "Invalid enum value 'pid'"),
        ({"control": {"gains": {"Kp": float("nan")}}}, "control.gains.Kp", ">= 0.0"),
        ({"control": {"gains": {"Kq": 1.0}}}, "control.gains", "unknown field `Kq`"),
        ({"limits": {"wheel_speed_rad_s": float("inf")}}, "limits.wheel_speed_rad_s", "<= 10000.0"),
        ({"drives": {"right": {"type": "odrive", "node_id": 64}}}, "drives.right.node_id", "<= 63"),
        ({"drives": {"left": {"type": "odrive", "node_id": 1, "direction": 2}}}, "drives.left.direction", "2"),
        ({"sim": {"start_pose": [0, 0]}}, "sim.start_pose", "length 3"),
        ({"drives": {"right": {"type": "odrive", "node_id": 1}, "left": {"type": "odrive", "node_id": 1}}},
         "drives.left.node_id", "must differ"),
        ({"drives": {"right": {"node_id": 1}}}, "drives.right", "missing required field `type`"),
        ({"drives": {"right": {"type": "cia402", "node_id": 2}}}, "drives", "same drive type"),
        ({"drives": {"right": {"type": "roboclaw", "port": "/dev/ttyACM0"},
                     "left": {"type": "roboclaw", "port": "/dev/ttyACM0"}}}, "drives.left.channel", "must differ"),
    ],
)
def test_bad_values_are_rejected_naming_file_key_path_and_expectation(
    raw: dict, path_text: str, expected_text: str
) -> None:
    with pytest.raises(ConfigError) as info:
        from_mapping(raw, "robot.yaml")
    message = str(info.value)
    assert message.startswith(f"robot.yaml: {path_text}:"), message
    assert expected_text in message, message


def test_overrides_are_parsed_as_yaml_and_land_at_their_key_path() -> None:
    overrides = ["sim.start_pose=[0, 0, 0.785]", "control.controller=proposed", "control.feedforward=true"]
    raw = apply_overrides({}, overrides)
    cfg = from_mapping(raw)
    assert cfg.sim is not None and cfg.sim.start_pose == (0.0, 0.0, 0.785)
    assert cfg.control.controller == "proposed"
    assert cfg.control.feedforward is True


def test_override_without_equals_sign_is_an_error() -> None:
    with pytest.raises(ConfigError, match=r"expected key\.path=value"):
        apply_overrides({}, ["control.controller"])


def test_running_config_round_trips_through_plain_data() -> None:
    cfg = load(REPO / "config" / "sim.yaml")
    assert from_mapping(to_builtins(cfg)) == cfg


def test_check_config_prints_ok_for_a_good_file_and_errors_for_a_bad_one(tmp_path: Path) -> None:
    good = subprocess.run(
        [sys.executable, "-m", "wmr_drive.cli", "check-config", str(REPO / "config" / "sim.yaml")],
        capture_output=True, text=True, timeout=60,
    )
    assert good.returncode == 0, good.stderr
    assert good.stdout.strip().endswith(": OK")
    bad_file = tmp_path / "bad.yaml"
    bad_file.write_text("robot:\n  wheel_radius_m: 0\n")
    bad = subprocess.run(
        [sys.executable, "-m", "wmr_drive.cli", "check-config", str(bad_file)],
        capture_output=True, text=True, timeout=60,
    )
    assert bad.returncode == 2
    assert f"{bad_file}: robot.wheel_radius_m: Expected `float` > 0.0, got 0" in bad.stderr
