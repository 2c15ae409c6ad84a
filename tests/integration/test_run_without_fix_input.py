"""`run` with localization on but no Zenoh session: a WARNING at start says no fix can arrive.

Real-time fixes reach the daemon only on `<prefix>/fix` over Zenoh; with telemetry.enabled: false
(or --no-telemetry) nothing subscribes and the embedded simulator's sim.pose_fixes go nowhere.
"""

from __future__ import annotations

import logging
import threading
import uuid
from pathlib import Path

import pytest

from wmr_drive.cli import app
from wmr_drive.cli.localization_setup import warn_without_fix_input
from wmr_drive.config import Config, load

REPO = Path(__file__).resolve().parents[2]


def _cfg(*overrides: str) -> Config:
    return load(REPO / "config" / "sim.yaml", [f"bus.channel=wmr-nofix-{uuid.uuid4().hex[:8]}", *overrides])


class _StopWhenRunning(logging.Handler):
    """Keeps the records and ends the daemon (its stop_event) once the control loop runs: start-up is over."""

    def __init__(self, stop: threading.Event) -> None:
        super().__init__()
        self.stop = stop
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)
        if record.getMessage().startswith("control loop running"):
            self.stop.set()


def _warnings_of_a_run(cfg: Config, tmp_path: Path, *, telemetry: bool = True) -> list[str]:
    stop = threading.Event()
    handler = _StopWhenRunning(stop)
    logger = logging.getLogger("wmr_drive")
    level = logger.level
    logger.setLevel(logging.INFO)  # the "control loop running" line ends the run
    logger.addHandler(handler)
    try:
        assert app.run_daemon(cfg, telemetry=telemetry, stop_event=stop) == 0
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)
    return [r.getMessage() for r in handler.records
            if r.levelno == logging.WARNING and "localization" in r.getMessage()]


def test_run_with_telemetry_off_warns_that_no_fix_can_arrive(tmp_path: Path) -> None:
    cfg = _cfg("telemetry.enabled=false", "localization.enabled=true",
               f"localization.state_file={tmp_path / 'c.json'}", "sim.pose_fixes={rate_hz: 5}")
    warnings = _warnings_of_a_run(cfg, tmp_path)
    assert len(warnings) == 1, warnings
    w = warnings[0]
    assert "localization.enabled: true" in w and "telemetry.enabled: false" in w
    assert "no pose fix can arrive" in w and "sim.pose_fixes are dropped" in w and "`simulate` is unaffected" in w


def test_run_with_no_telemetry_flag_warns_too_and_without_sim_fixes_does_not_mention_them(tmp_path: Path) -> None:
    cfg = _cfg("localization.enabled=true", f"localization.state_file={tmp_path / 'c.json'}")
    warnings = _warnings_of_a_run(cfg, tmp_path, telemetry=False)
    assert len(warnings) == 1 and "--no-telemetry" in warnings[0] and "sim.pose_fixes" not in warnings[0]


@pytest.mark.parametrize(("overrides", "telemetry"), [
    (("localization.enabled=true",), True),  # a session: the subscriber is there
    (("telemetry.enabled=false",), False),  # no localization: nothing is missing
])
def test_no_warning_when_fixes_can_arrive_or_are_not_wanted(overrides: tuple[str, ...], telemetry: bool,
                                                             caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.WARNING, logger="wmr_drive")
    assert warn_without_fix_input(_cfg(*overrides), telemetry) is None
    assert not caplog.records
