"""`wmr-drive commission --live`: the same session in real time (the control loop on its own
thread, the embedded simulator), on blocks with answers on stdin."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import pytest

from wmr_drive.cli.main import main

pytestmark = pytest.mark.realtime

REPO = Path(__file__).resolve().parents[2]


def test_live_on_blocks_finds_a_reversed_right_wheel_and_ends_at_zero(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setattr("sys.stdin", io.StringIO("right backward\nleft forward\n"))
    log = tmp_path / "session.csv"
    code = main(["commission", "--config", str(REPO / "config" / "sim.yaml"), "--live",
                 "--set", "sim.wiring.right.direction=-1", "--set", "telemetry.enabled=false",
                 "--no-dynamics", "--json", "--log", str(log)])
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert code == 0, captured.err
    assert [f["code"] for f in out["findings"]] == ["reversed_wheel"]
    assert out["changes"] == {"drives.right.direction": -1} and out["dynamics"] == {}
    assert "right drive armed: state CLOSED_LOOP_CONTROL" in captured.err
    rows = list(csv.DictReader(log.open()))
    spun = {w: sum(1 for r in rows if float(r[f"{w}_cmd_rad_s"]) > 0.0) for w in ("right", "left")}
    assert all(n > 100 for n in spun.values()), spun  # each drive spun for about its 2 s
    assert float(rows[-1]["right_cmd_rad_s"]) == 0.0 and float(rows[-1]["left_cmd_rad_s"]) == 0.0
