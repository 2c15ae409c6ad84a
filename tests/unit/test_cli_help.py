"""`wmr-drive --help` describes every sub-command as it is (calibrate has two methods)."""

from __future__ import annotations

import pytest

from wmr_drive.cli.main import main


def test_the_calibrate_help_line_names_both_methods(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())  # argparse wraps the help lines
    assert "calibrate the odometry: UMBmark without fixes (umbmark) or a guided run with pose fixes (fixes)" in text
    assert "UMBmark squares without fixes" not in text
    with pytest.raises(SystemExit):
        main(["calibrate", "--help"])
    sub = capsys.readouterr().out
    assert "umbmark" in sub and "fixes" in sub
