"""`wmr-drive record ROBOT --out run.csv|run.mcap`: a robot's telemetry until SIGINT/SIGTERM.

The format follows the extension: CSV (below), or `.mcap` with the channels of the Foxglove
server (`telemetry.mcap_writer.RecordingLog`: the same cycles, plus every status as received).

One row per control cycle that was published on all of `pose`, `errors` and `wheels` (joined on
`seq`); `state` is the latest `status` received before the row was written. The reference pose
columns come from the `errors` payload (x_ref_m, y_ref_m, theta_ref_rad, published beside the
errors). `t_s` is the cycle's UNIX time. A cycle missing one of its three samples (dropped under
congestion) is left out rather than written half empty.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import queue
import sys
import threading
import time
from pathlib import Path
from typing import Any, TextIO

import msgspec
import zenoh

from wmr_drive.runtime.process import ProcessGuard
from wmr_drive.telemetry.session import (
    ZenohConfigError,
    add_connection_arguments,
    close_session,
    open_cli_session,
    robot_prefix,
)

COLUMNS = (
    "t_s", "x_m", "y_m", "theta_rad", "x_ref_m", "y_ref_m", "theta_ref_rad",
    "along_track_m", "cross_track_m", "distance_m", "heading_err_rad",
    "right_cmd_rad_s", "left_cmd_rad_s", "right_rad_s", "left_rad_s", "state",
    "v_ref_m_s", "omega_ref_rad_s",  # appended (issue 16): the reference's own velocity
)
EXIT_OK = 0
EXIT_BAD_OUTPUT = 2
EXIT_CONNECT = 4
_PENDING_LIMIT = 64  # cycles kept waiting for their missing parts before they are given up


def row_of(pose: dict[str, Any], errors: dict[str, Any], wheels: dict[str, Any], state: str) -> list[Any]:
    """One CSV row, in COLUMNS order."""
    right, left = wheels.get("right") or {}, wheels.get("left") or {}
    return [
        pose.get("t"), pose.get("x_m"), pose.get("y_m"), pose.get("theta_rad"),
        errors.get("x_ref_m"), errors.get("y_ref_m"), errors.get("theta_ref_rad"),
        errors.get("along_track_m"), errors.get("cross_track_m"), errors.get("distance_m"),
        errors.get("heading_rad"),
        right.get("cmd_rad_s"), left.get("cmd_rad_s"), right.get("rad_s"), left.get("rad_s"),
        state, errors.get("v_ref_m_s"), errors.get("omega_ref_rad_s"),
    ]


Parts = tuple[dict[str, Any], dict[str, Any], dict[str, Any], str]  # pose, errors, wheels, state


class Joiner:
    """Joins pose/errors/wheels samples by seq into rows; not thread-safe (one consumer thread)."""

    def __init__(self) -> None:
        self.state = ""
        self._pending: dict[int, dict[str, dict[str, Any]]] = {}
        self.rows_written = 0

    def add(self, topic: str, payload: dict[str, Any]) -> list[list[Any]]:
        """Feed one decoded sample; returns the rows it completes (zero or one)."""
        return [row_of(*parts) for parts in self.add_parts(topic, payload)]

    def add_parts(self, topic: str, payload: dict[str, Any]) -> list[Parts]:
        """Feed one decoded sample; returns the cycles it completes (zero or one)."""
        if topic == "status":
            state = payload.get("state")
            if isinstance(state, str):
                self.state = state
            return []
        seq = payload.get("seq")
        if not isinstance(seq, int):
            return []
        parts = self._pending.setdefault(seq, {})
        parts[topic] = payload
        if len(parts) < 3:
            if len(self._pending) > _PENDING_LIMIT:
                del self._pending[min(self._pending)]
            return []
        del self._pending[seq]
        self.rows_written += 1
        return [(parts["pose"], parts["errors"], parts["wheels"], self.state)]


class _CsvOut:
    def __init__(self, out: TextIO) -> None:
        self._out = out
        self._writer = csv.writer(out)
        self._writer.writerow(COLUMNS)
        out.flush()

    def cycle(self, parts: Parts, received_ns: int) -> None:
        self._writer.writerow(row_of(*parts))

    def status(self, payload: dict[str, Any], data: bytes, received_ns: int) -> None:
        pass  # the CSV carries the state in each row

    def flush(self) -> None:
        self._out.flush()


class _McapOut:
    def __init__(self, log: Any) -> None:
        self._log = log  # a telemetry.mcap_writer.RecordingLog

    def cycle(self, parts: Parts, received_ns: int) -> None:
        self._log.write_parts(*parts, received_ns)

    def status(self, payload: dict[str, Any], data: bytes, received_ns: int) -> None:
        t = payload.get("t")
        if isinstance(t, int | float):
            self._log.write_status(data, float(t), received_ns)

    def flush(self) -> None:
        pass  # the summary is written on close


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_connection_arguments(parser)
    parser.add_argument("--prefix", default=None, help="key prefix instead of wmr/ROBOT")
    parser.add_argument("--out", required=True, metavar="FILE",
                        help="output file: .mcap for MCAP (Foxglove channels), anything else CSV (- for stdout)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="stop after this many seconds (default: until SIGINT/SIGTERM)")
    parser.add_argument("robot", metavar="ROBOT", help="robot id (key prefix wmr/ROBOT)")


def run(args: argparse.Namespace) -> int:
    prefix = robot_prefix(args.robot, args.prefix)
    stop = threading.Event()
    with contextlib.ExitStack() as stack:
        try:
            sink = _open_output(args.out, stack)
        except OSError as exc:
            print(f"record: cannot write {args.out}: {exc.strerror}", file=sys.stderr)
            return EXIT_BAD_OUTPUT
        except ImportError as exc:  # McapUnavailable names the extra to install
            print(f"record: {exc}", file=sys.stderr)
            return EXIT_BAD_OUTPUT
        stack.enter_context(ProcessGuard(stop, crashes=False))  # a stop signal ends the recording cleanly
        try:
            session = open_cli_session(args)
        except (ZenohConfigError, zenoh.ZError) as exc:
            print(f"record: cannot connect: {exc}", file=sys.stderr)
            return EXIT_CONNECT
        try:
            rows = _record(session, prefix, sink, stop, args.duration)
        finally:
            close_session(session)
        print(f"record: {rows} rows written to {args.out}", file=sys.stderr)
        return EXIT_OK


def _open_output(path: str, stack: contextlib.ExitStack) -> _CsvOut | _McapOut:
    if path.lower().endswith(".mcap"):
        from wmr_drive.telemetry.mcap_writer import McapUnavailable, RecordingLog

        try:
            log = RecordingLog(path)
        except McapUnavailable as exc:
            raise ImportError(str(exc)) from None
        stack.callback(log.close)
        return _McapOut(log)
    if path == "-":
        return _CsvOut(sys.stdout)
    return _CsvOut(stack.enter_context(Path(path).open("w", newline="", encoding="utf-8")))


def _record(session: zenoh.Session, prefix: str, sink: _CsvOut | _McapOut, stop: threading.Event,
            duration_s: float | None) -> int:
    inbox: queue.SimpleQueue[tuple[str, bytes, int]] = queue.SimpleQueue()

    def on_sample(topic: str) -> Any:
        # zenoh's callback threads only queue the bytes; decoding and writing happen here.
        return lambda sample: inbox.put((topic, sample.payload.to_bytes(), time.time_ns()))

    subscribers = [session.declare_subscriber(f"{prefix}/{t}", on_sample(t))
                   for t in ("status", "pose", "errors", "wheels")]
    joiner = Joiner()
    end_s = None if duration_s is None else time.monotonic() + duration_s
    try:
        while not stop.is_set() and (end_s is None or time.monotonic() < end_s):
            try:
                batch = [inbox.get(timeout=0.1)]
            except queue.Empty:
                continue
            while True:  # drain what is there, then write and flush once
                try:
                    batch.append(inbox.get_nowait())
                except queue.Empty:
                    break
            for topic, data, received_ns in batch:
                try:
                    payload = msgspec.json.decode(data)
                except msgspec.DecodeError:
                    continue
                if not isinstance(payload, dict):
                    continue
                if topic == "status":
                    sink.status(payload, data, received_ns)
                for parts in joiner.add_parts(topic, payload):
                    sink.cycle(parts, received_ns)
            sink.flush()
    finally:
        for sub in subscribers:
            try:
                sub.undeclare()  # type: ignore[no-untyped-call]
            except Exception:  # session closed under us: nothing left to undeclare
                continue
    return joiner.rows_written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="wmr-drive record", description=__doc__)
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
