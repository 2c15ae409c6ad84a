"""Reads a run from an MCAP file (`simulate --log x.mcap`, `record ... --out x.mcap`) as a RunLog.

One row per cycle present on all of `/odometry`, `/errors` and `/wheels` (joined on `seq`, as
`record` joins the Zenoh keys), in seq order; `state` is that of the latest `/status` logged at
or before the cycle; the truth columns come from `/truth` when the file has it (simulate).
Columns and units are those of the CSV logs (`run_metrics.FLOAT_COLUMNS`).
"""

from __future__ import annotations

import bisect
import math
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

from wmr_drive.tools.run_metrics import FLOAT_COLUMNS, REFERENCE_VELOCITY_COLUMNS, TRUTH_COLUMNS, RunLog

TOPICS = ("/odometry", "/errors", "/wheels", "/status", "/truth")


def _f(value: Any) -> float:
    return float(value) if isinstance(value, int | float) else math.nan


def _row(pose: dict[str, Any], errors: dict[str, Any], wheels: dict[str, Any]) -> list[float]:
    right, left = wheels.get("right") or {}, wheels.get("left") or {}
    return [
        _f(pose.get("t")), _f(pose.get("x_m")), _f(pose.get("y_m")), _f(pose.get("theta_rad")),
        _f(errors.get("x_ref_m")), _f(errors.get("y_ref_m")), _f(errors.get("theta_ref_rad")),
        _f(errors.get("along_track_m")), _f(errors.get("cross_track_m")), _f(errors.get("distance_m")),
        _f(errors.get("heading_rad")),
        _f(right.get("cmd_rad_s")), _f(left.get("cmd_rad_s")), _f(right.get("rad_s")), _f(left.get("rad_s")),
    ]


def load_run_mcap(path: str | Path) -> RunLog:
    """The run in an MCAP file; ValueError if it is not one of ours (no /odometry channel)."""
    try:
        from mcap.exceptions import McapError
        from mcap.reader import make_reader
    except ImportError:
        raise RuntimeError("reading MCAP needs the mcap package: pip install 'wmr-drive[mcap]'") from None
    parts: dict[str, dict[int, tuple[int, dict[str, Any]]]] = {t: {} for t in TOPICS if t != "/status"}
    statuses: list[tuple[int, str]] = []
    decode = msgspec.json.decode
    with open(path, "rb") as fh:
        try:
            reader = make_reader(fh)
            for _schema, channel, message in reader.iter_messages(topics=list(TOPICS)):
                try:
                    payload = decode(message.data)
                except msgspec.DecodeError:
                    continue
                if not isinstance(payload, dict):
                    continue
                if channel.topic == "/status":
                    statuses.append((message.log_time, str(payload.get("state", ""))))
                elif isinstance(payload.get("seq"), int):
                    parts[channel.topic][payload["seq"]] = (message.log_time, payload)
        except McapError as exc:
            raise ValueError(f"{path}: not a readable MCAP file: {exc}") from None
    return _assemble(parts, statuses, str(path))


def _assemble(parts: dict[str, dict[int, tuple[int, dict[str, Any]]]], statuses: list[tuple[int, str]],
              source: str) -> RunLog:
    odometry, errors, wheels, truth = (parts[t] for t in ("/odometry", "/errors", "/wheels", "/truth"))
    if not odometry:
        raise ValueError(f"{source}: no /odometry messages: not a wmr-drive run")
    seqs = sorted(set(odometry) & set(errors) & set(wheels))
    statuses.sort(key=lambda item: item[0])
    status_times = [t for t, _ in statuses]
    rows: list[list[float]] = []
    states: list[str] = []
    truth_rows: list[list[float]] = []
    ref_rows: list[list[float]] = []
    for seq in seqs:
        log_time, pose = odometry[seq]
        rows.append(_row(pose, errors[seq][1], wheels[seq][1]))
        k = bisect.bisect_right(status_times, log_time)
        states.append(statuses[k - 1][1] if k else "")
        true = truth.get(seq, (0, {}))[1]
        truth_rows.append([_f(true.get(c)) for c in TRUTH_COLUMNS])
        ref_rows.append([_f(errors[seq][1].get(c)) for c in REFERENCE_VELOCITY_COLUMNS])
    table = np.array(rows, dtype=np.float64).reshape(len(rows), len(FLOAT_COLUMNS))
    columns = {c: table[:, k].copy() for k, c in enumerate(FLOAT_COLUMNS)}
    ref_table = np.array(ref_rows, dtype=np.float64).reshape(len(rows), len(REFERENCE_VELOCITY_COLUMNS))
    columns.update({c: ref_table[:, k].copy() for k, c in enumerate(REFERENCE_VELOCITY_COLUMNS)})
    if truth:
        truth_table = np.array(truth_rows, dtype=np.float64).reshape(len(rows), len(TRUTH_COLUMNS))
        columns.update({c: truth_table[:, k].copy() for k, c in enumerate(TRUTH_COLUMNS)})
    return RunLog(columns, tuple(states))
