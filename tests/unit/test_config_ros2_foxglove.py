"""telemetry.ros2 and telemetry.foxglove in the config schema, and what the CLI builds from them."""

from __future__ import annotations

import re

import pytest

from wmr_drive.cli.telemetry_build import ros2_settings_from
from wmr_drive.config import ConfigError, from_mapping


def test_ros2_is_off_by_default_and_foxglove_absent() -> None:
    t = from_mapping({}).telemetry
    assert ros2_settings_from(t) is None and t.foxglove is None


def test_the_older_keys_are_aliases_of_ros2_enabled_and_prefix() -> None:
    s = ros2_settings_from(from_mapping({"telemetry": {"ros2_odom": True, "ros2_prefix": "robot1"}}).telemetry)
    assert s is not None and s.prefix == "robot1" and s.key_layout == "bridge" and s.cmd_vel
    same = from_mapping({"telemetry": {"ros2_prefix": "/robot1", "ros2": {"enabled": True, "prefix": "robot1"}}})
    assert ros2_settings_from(same.telemetry) is not None
    with pytest.raises(ConfigError, match=r"ros2_prefix .* and ros2\.prefix .* differ"):
        from_mapping({"telemetry": {"ros2_prefix": "a", "ros2": {"prefix": "b"}}}, "robot.yaml")


def test_every_ros2_setting_reaches_the_settings() -> None:
    cfg = from_mapping({"telemetry": {"ros2": {
        "enabled": True, "prefix": "/fleet/r2/", "key_layout": "rmw_zenoh", "domain_id": 7, "odom_frame": "r2_odom",
        "base_frame": "r2_base", "publish_tf": False, "cmd_vel": False, "cmd_vel_type": "twist_stamped",
        "joint_names": ["rw", "lw"], "pose_variance": [0.1, 0.2, 0.3], "twist_variance": [0.4, 0.5]}}})
    s = ros2_settings_from(cfg.telemetry)
    assert s is not None
    assert (s.prefix, s.namespace, s.key_layout, s.domain_id) == ("/fleet/r2/", "fleet/r2", "rmw_zenoh", 7)
    assert (s.publish_tf, s.cmd_vel, s.cmd_vel_type) == (False, False, "twist_stamped")
    m = s.messages
    assert (m.odom_frame, m.base_frame, m.joint_names) == ("r2_odom", "r2_base", ("rw", "lw"))
    assert (m.pose_variance, m.twist_variance) == ((0.1, 0.2, 0.3), (0.4, 0.5))


@pytest.mark.parametrize(("ros2", "where"), [
    ({"prefix": "a//b"}, "telemetry.ros2.prefix"),
    ({"prefix": "robot 1"}, "telemetry.ros2.prefix"),
    ({"odom_frame": "odom/x"}, "telemetry.ros2.odom_frame"),
    ({"key_layout": "dds"}, "telemetry.ros2.key_layout"),
    ({"cmd_vel_type": "twist3d"}, "telemetry.ros2.cmd_vel_type"),
    ({"domain_id": 233}, "telemetry.ros2.domain_id"),
    ({"pose_variance": [0.1, 0.0, 0.1]}, "telemetry.ros2.pose_variance"),
    ({"joint_names": ["only_one"]}, "telemetry.ros2.joint_names"),
    ({"colour": "red"}, "telemetry.ros2"),
])
def test_bad_ros2_settings_name_their_key(ros2: dict[str, object], where: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(f"robot.yaml: {where}")):
        from_mapping({"telemetry": {"ros2": ros2}}, "robot.yaml")


def test_foxglove_section_defaults_to_loopback_and_checks_the_port() -> None:
    fox = from_mapping({"telemetry": {"foxglove": {"port": 9000}}}).telemetry.foxglove
    assert fox is not None and (fox.host, fox.port) == ("127.0.0.1", 9000)
    assert from_mapping({"telemetry": {"foxglove": {}}}).telemetry.foxglove.port == 8765  # type: ignore[union-attr]
    with pytest.raises(ConfigError, match=r"telemetry\.foxglove\.port"):
        from_mapping({"telemetry": {"foxglove": {"port": 70000}}}, "robot.yaml")


def test_the_older_prefix_key_is_checked_as_a_namespace_too() -> None:
    with pytest.raises(ConfigError, match=r"ros2_prefix: 'a\*' is not a ROS namespace"):
        from_mapping({"telemetry": {"ros2_prefix": "a*"}}, "robot.yaml")
