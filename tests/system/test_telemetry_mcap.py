"""MCAP from `simulate --log x.mcap` and `record ... --out x.mcap`, read back with the mcap reader.

Checked: the channels and schemas (those of the Foxglove server), message counts per channel,
log times (the cycles' own stamps, to the nanosecond), and the content: the MCAP of a simulated
run holds exactly the numbers of its CSV log; `wmr-drive plot` draws it.
"""

from __future__ import annotations

import json
import sys
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("mcap")

from mcap.reader import make_reader

from wmr_drive.cli import app, main
from wmr_drive.config import load
from wmr_drive.telemetry.foxglove_schemas import channel_specs
from wmr_drive.telemetry.mcap_writer import ns_of
from wmr_drive.tools.mcap_log import load_run_mcap
from wmr_drive.tools.run_metrics import load_run_csv

sys.path.insert(0, str(Path(__file__).resolve().parent))
import telemetry_helpers as th

TRAJECTORY = {"kind": "line", "start": [0, 0], "end": [1, 0.5], "speed": 0.2}
DURATION_S = 3.0
CYCLE_TOPICS = ("/tf", "/pose", "/reference_pose", "/odometry", "/errors", "/wheels")


def _read(path: Path) -> tuple[Any, Any, dict[str, list[tuple[int, int, int, Any]]]]:
    """(header, summary, topic -> [(log_time, publish_time, sequence, decoded JSON)])."""
    messages: dict[str, list[tuple[int, int, int, Any]]] = defaultdict(list)
    with path.open("rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        header, summary = reader.get_header(), reader.get_summary()
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            messages[channel.topic].append((message.log_time, message.publish_time, message.sequence,
                                            json.loads(message.data)))
    return header, summary, messages


def _check_channels(summary: Any, with_truth: bool) -> None:
    specs = {s.topic: s for s in channel_specs(with_truth=with_truth)}
    channels = {c.topic: c for c in summary.channels.values()}
    assert set(channels) == set(specs)
    for topic, channel in channels.items():
        schema = summary.schemas[channel.schema_id]
        assert channel.message_encoding == "json"
        assert (schema.name, schema.encoding) == (specs[topic].schema_name, "jsonschema")
        assert json.loads(schema.data) == specs[topic].schema


@pytest.mark.clock_free
def test_simulate_writes_mcap_with_every_cycle_and_the_csv_s_numbers(tmp_path: Path) -> None:
    cfg = load(th.REPO / "config" / "sim.yaml")
    mcap_path, csv_path = tmp_path / "run.mcap", tmp_path / "run.csv"
    summary_run = app.simulate(cfg, TRAJECTORY, DURATION_S, log_path=str(mcap_path))
    app.simulate(cfg, TRAJECTORY, DURATION_S, log_path=str(csv_path))  # lock-step: the same run again
    cycles = summary_run["cycles"]
    header, summary, messages = _read(mcap_path)
    assert header.library == "wmr-drive"
    _check_channels(summary, with_truth=True)
    counts = summary.statistics.channel_message_counts
    by_topic = {summary.channels[cid].topic: n for cid, n in counts.items()}
    for topic in (*CYCLE_TOPICS, "/truth"):
        assert by_topic[topic] == cycles == len(messages[topic]), topic
    assert summary.statistics.message_count == sum(len(m) for m in messages.values())
    rows = load_run_csv(csv_path)
    # Log times: the cycle's robot time since the start, to the nanosecond; sequence numbers from 1.
    expected_ns = [ns_of(t) for t in rows["t_s"]]
    for topic in CYCLE_TOPICS:
        assert [m[0] for m in messages[topic]] == pytest.approx(expected_ns, abs=1e5)  # CSV rounds t_s to 0.1 ms
        assert [m[2] for m in messages[topic]] == list(range(1, cycles + 1))
        assert all(m[0] == m[1] for m in messages[topic])
    poses = messages["/pose"]
    assert all((m[3]["timestamp"]["sec"] * 10**9 + m[3]["timestamp"]["nsec"]) == m[0] for m in poses)
    assert np.all(np.diff([m[0] for m in poses]) == 10_000_000)  # 100 Hz, exactly
    # Status: at 2 Hz of robot time plus one at every state change, each stamped at its cycle.
    statuses = messages["/status"]
    changes = sum(a != b for a, b in zip(rows.state, rows.state[1:], strict=False)) + 1
    assert DURATION_S * 2 <= len(statuses) <= DURATION_S * 2 + changes + 1
    tracking_at = next(i for i, s in enumerate(rows.state) if s == "TRACKING")
    assert (expected_ns[tracking_at], "TRACKING") in [(m[0], m[3]["state"]) for m in statuses]
    assert 1 <= by_topic["/path/driven"] <= cycles and 1 <= by_topic["/path/reference"] <= cycles
    # The numbers: the RunLog read from the MCAP equals the CSV's, column by column.
    run = load_run_mcap(mcap_path)
    assert run.state == rows.state
    for column, values in rows.columns.items():
        atol = 5e-5 if column == "t_s" else 0.0
        np.testing.assert_allclose(run[column], values, rtol=0, atol=atol, err_msg=column)
    png = tmp_path / "run.png"
    assert main.main(["plot", str(mcap_path), "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.clock_free
def test_simulate_csv_output_is_unchanged_by_the_mcap_option(tmp_path: Path) -> None:
    """The format follows the extension only: a .csv log stays the CSV of before."""
    cfg = load(th.REPO / "config" / "sim.yaml")
    out = tmp_path / "run.csv"
    app.simulate(cfg, TRAJECTORY, 0.5, log_path=str(out))
    assert out.read_text().splitlines()[0] == ",".join(app.CSV_COLUMNS)


def test_record_writes_mcap_with_the_received_cycles_and_statuses(tmp_path: Path) -> None:
    out = tmp_path / "rec.mcap"
    with th.server("--status-rate-hz", "5", prefix="wmr/rec") as (_, port):
        done = th.run_cli("record", "--connect", th.endpoint(port), "rec", "--out", str(out), "--duration", "2")
    assert done.returncode == 0, done.stderr
    rows = int(done.stderr.split("record: ")[1].split(" rows")[0])
    header, summary, messages = _read(out)
    assert header.library == "wmr-drive"
    _check_channels(summary, with_truth=False)
    assert 70 <= rows <= 105, rows  # 50 Hz for 2 s, a few lost while the subscriptions settle
    for topic in CYCLE_TOPICS:
        assert len(messages[topic]) == rows, topic
    odometry = messages["/odometry"]
    seqs = [m[3]["seq"] for m in odometry]
    assert seqs == sorted(seqs) and len(set(seqs)) == rows
    for log_time, publish_time, _, pose in odometry:
        assert log_time == ns_of(pose["t"])  # the cycle's own stamp
        assert publish_time >= log_time  # received after it was sent
    by_t = {m[3]["t"]: m[0] for m in odometry}
    for topic in ("/pose", "/tf"):
        for log_time, _, _, msg in messages[topic]:
            assert msg["timestamp"]["sec"] * 10**9 + msg["timestamp"]["nsec"] == log_time
        assert sorted(m[0] for m in messages[topic]) == sorted(by_t.values())
    statuses = messages["/status"]
    assert 8 <= len(statuses) <= 13, len(statuses)  # 5 Hz for 2 s
    assert all(m[0] == ns_of(m[3]["t"]) and m[3]["state"] == "IDLE" for m in statuses)
    assert Counter(m[3]["seq"] for m in statuses).most_common(1)[0][1] == 1
    run = load_run_mcap(out)
    assert len(run) == rows and not run.has_truth
    # Each cycle's state is that of the latest status before it: none yet for the first cycles.
    first = run.state.index("IDLE")
    assert set(run.state[:first]) <= {""} and set(run.state[first:]) == {"IDLE"} and first < 15
    np.testing.assert_array_equal(run["along_track_m"], 0.1)  # the fake's constant
