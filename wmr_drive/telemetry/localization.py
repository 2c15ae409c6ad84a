"""The localization's keys on Zenoh: the `<prefix>/fix` subscriber and the `cmd/calibration` handler.

A fix is validated twice, like every command: here its JSON (`schema.FixMessage`: unknown
fields, non-finite or out-of-range numbers), then by the daemon (the capture stamp, on the
caller's thread); either rejection is counted in `rejected_commands` and `rejected_fixes`. A good
fix is only queued: the control thread applies it (`ControlCore.submit_fix`).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import zenoh

from wmr_drive.runtime.api import CommandError, LocalizationCommands
from wmr_drive.telemetry import schema

__all__ = ["calibration_handler", "fix_callback", "localization_of"]

log = logging.getLogger(__name__)


def localization_of(commands: object) -> LocalizationCommands | None:
    """The commands' localization side when it is on, else None (no fix subscriber, no odom_raw)."""
    if isinstance(commands, LocalizationCommands) and commands.accepts_fixes:
        return commands
    return None


def fix_callback(commands: LocalizationCommands, count: Callable[[str], None],
                 log_limited: Callable[..., None]) -> Callable[[zenoh.Sample], None]:
    """The `<prefix>/fix` subscriber's callback (runs on a Zenoh thread: decodes, checks, queues)."""

    def on_fix(sample: zenoh.Sample) -> None:
        try:
            fix = schema.decode_command(sample.payload.to_bytes(), schema.FixMessage)
            commands.fix(fix.x_m, fix.y_m, fix.theta_rad, fix.t_capture_s, fix.std_xy_m, fix.std_theta_rad,
                         fix.source)
            count("fixes_received")
        except (schema.RejectedCommand, CommandError) as exc:
            count("rejected_commands")
            count("rejected_fixes")
            log_limited("fix", "rejected fix: %s", exc)
        except Exception:
            log.exception("fix failed")

    return on_fix


def calibration_handler(commands: object) -> Callable[[bytes | None], dict[str, Any]]:
    """`cmd/calibration`: the daemon's configured and estimated geometry (an error without localization)."""

    def handle(payload: bytes | None) -> dict[str, Any]:
        schema.decode_command(payload, schema.Empty, allow_empty=True)
        if not isinstance(commands, LocalizationCommands):
            raise CommandError("calibration: this daemon has no localization")
        return commands.calibration()

    return handle
