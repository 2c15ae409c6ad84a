"""`calibrate umbmark` when the operator's input ends (stdin EOF): a clear error, exit 2, robot stopped.

Before, the prompt's EOFError came out as a traceback (exit 1), also when a --measurements file
ran out and the prompt took over.
"""

from __future__ import annotations

import io
import uuid
from pathlib import Path

import pytest

from wmr_drive.cli.main import EXIT_CONFIG, main
from wmr_drive.tools.calibrate import live as calibrate_live

REPO = Path(__file__).resolve().parents[2]
CONFIG = str(REPO / "config" / "sim.yaml")
SHORT = ["--runs", "1", "--straight-runs", "1", "--passes", "1", "--min-passes", "1", "--side", "0.3",
         "--distance", "0.3", "--speed", "0.3", "--no-baseline"]


class _Stdin(io.StringIO):
    """stdin with these lines, then EOF; each read is noted in `events`."""

    def __init__(self, text: str, events: list[str]) -> None:
        super().__init__(text)
        self.events = events

    def readline(self, size: int | None = -1) -> str:  # type: ignore[override]
        line = super().readline(-1 if size is None else size)
        self.events.append("read" if line else "eof")
        return line


def _calibrate(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], stdin: str,
               *args: str, events: list[str] | None = None) -> tuple[int, str]:
    monkeypatch.setattr("sys.stdin", _Stdin(stdin, [] if events is None else events))
    code = main(["calibrate", "--config", CONFIG, "--set", f"bus.channel=wmr-eof-{uuid.uuid4().hex[:8]}",
                 "--set", "telemetry.enabled=false", "umbmark", *SHORT, *args])
    return code, capsys.readouterr().err


def test_the_prompt_at_eof_is_a_clear_error_with_exit_2(monkeypatch: pytest.MonkeyPatch,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    code, err = _calibrate(monkeypatch, capsys, "")
    assert code == EXIT_CONFIG
    assert "config error: calibrate umbmark: the input ended (EOF) before the measured end of " \
           "pass 1 straight 1/1 was typed; nothing calibrated. Give every measured end in --measurements FILE" in err
    assert "Traceback" not in err and "EOFError" not in err


def test_a_measurements_file_that_runs_out_then_eof_says_so(monkeypatch: pytest.MonkeyPatch,
                                                            capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "m.yaml"
    path.write_text("- [0.3, 0.0]\n", encoding="utf-8")
    code, err = _calibrate(monkeypatch, capsys, "", "--measurements", str(path))
    assert code == EXIT_CONFIG
    assert f"--measurements {path}: ran out (1 given) and then the input ended (EOF) before the measured end " \
           "of pass 1 CW 1/1 was typed" in err
    assert "Traceback" not in err


def test_live_eof_at_the_mark_or_the_measurement_leaves_the_robot_stopped(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    events: list[str] = []
    close = calibrate_live.RealtimeDaemon.close

    def noted_close(self: calibrate_live.RealtimeDaemon) -> None:
        close(self)  # zero and IDLE on both drives, then everything closed
        events.append("stopped")

    monkeypatch.setattr(calibrate_live.RealtimeDaemon, "close", noted_close)
    # EOF instead of the Enter that confirms the robot is on the mark: no run starts
    code, err = _calibrate(monkeypatch, capsys, "", "--live", events=events)
    assert code == EXIT_CONFIG and events == ["eof"]
    assert "before the robot was confirmed on the mark for pass 1 straight 1/1" in err
    assert "the robot is stopped (zero velocity, drives disabled)" in err and "Traceback" not in err
    # Enter, the run in real time, then EOF at its measurement: the daemon was stopped before the prompt
    events.clear()
    code, err = _calibrate(monkeypatch, capsys, "\n", "--live", events=events)
    assert code == EXIT_CONFIG
    assert events == ["read", "stopped", "eof"]
    assert "before the measured end of pass 1 straight 1/1 was typed" in err
    assert "the robot is stopped" in err and "Traceback" not in err
