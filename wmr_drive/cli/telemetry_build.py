"""Builds the ROS 2, Foxglove and MCAP parts of the telemetry from the config (for cli/app.py).

Kept apart from app.py so the composition root only calls in: `ros2_settings_from` for the
TelemetryServer, `start_foxglove` beside it, `open_simulation_log` for `simulate --log x.mcap`.
"""

from __future__ import annotations

from contextlib import ExitStack
from typing import Any

from wmr_drive.config import Config, ConfigError, TelemetryConfig
from wmr_drive.runtime.api import DaemonCommands
from wmr_drive.telemetry.ros2 import MessageOptions
from wmr_drive.telemetry.ros2_keys import Ros2Settings


def ros2_settings_from(t: TelemetryConfig) -> Ros2Settings | None:
    """The ROS 2 settings of telemetry.ros2 (aliases ros2_odom, ros2_prefix folded in); None if off."""
    r = t.ros2_settings()
    if not r.enabled:
        return None
    return Ros2Settings(
        prefix=r.prefix, key_layout=r.key_layout, domain_id=r.domain_id, publish_tf=r.publish_tf,
        cmd_vel=r.cmd_vel, cmd_vel_type=r.cmd_vel_type,
        messages=MessageOptions(odom_frame=r.odom_frame, base_frame=r.base_frame, joint_names=r.joint_names,
                                pose_variance=r.pose_variance, twist_variance=r.twist_variance),
    )


def _frames(t: TelemetryConfig) -> tuple[str, str]:
    r = t.ros2_settings()
    return r.odom_frame, r.base_frame


def start_foxglove(cfg: Config, commands: DaemonCommands, stack: ExitStack) -> Any:
    """Serve Foxglove when telemetry.foxglove is set; stopped by `stack`. Returns the server or None."""
    t = cfg.telemetry
    if t.foxglove is None:
        return None
    from wmr_drive.telemetry.foxglove_server import FoxgloveServer, FoxgloveUnavailable

    odom_frame, base_frame = _frames(t)
    server = FoxgloveServer(commands, t.foxglove.host, t.foxglove.port, t.rate_hz, t.status_rate_hz,
                            odom_frame=odom_frame, base_frame=base_frame, name=f"wmr-drive {cfg.robot.id}")
    try:
        server.start()
    except FoxgloveUnavailable as exc:
        raise ConfigError(f"telemetry.foxglove: {exc}") from None
    except RuntimeError as exc:  # foxglove-sdk's FoxgloveError: the port is taken, the host unknown
        server.stop()
        raise ConfigError(f"telemetry.foxglove: cannot serve on {t.foxglove.host}:{t.foxglove.port}: {exc}") from None
    stack.callback(server.stop)
    return server


def open_simulation_log(path: str, cfg: Config, core: Any, stack: ExitStack) -> Any:
    """A telemetry.mcap_writer.SimulationLog for `simulate --log path.mcap`, closed by `stack`."""
    from wmr_drive.telemetry.mcap_writer import McapUnavailable, SimulationLog

    odom_frame, base_frame = _frames(cfg.telemetry)
    try:
        log = SimulationLog(path, core.status, cfg.telemetry.status_rate_hz, odom_frame=odom_frame,
                            base_frame=base_frame)
    except McapUnavailable as exc:
        raise ConfigError(f"--log: {exc}") from None
    stack.callback(log.close)
    return log
