"""MCAP files with the Foxglove channels: `simulate --log run.mcap` and `record ROBOT --out run.mcap`.

The channels, schemas and messages are those of the live Foxglove server (`foxglove_schemas`,
`foxglove_feed`), so a recording opens in Foxglove with the same layout (docs/foxglove-layout.json).
JSON messages, zstd-compressed chunks, a summary with statistics (the `mcap` package, optional:
`pip install 'wmr-drive[mcap]'`). A message's log time is its sample's time stamp [ns since
the UNIX epoch; simulate: robot time since the start of the run]; its publish time is when it
was received (record) or the same (simulate). Sequence numbers count per channel from 1.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from types import TracebackType
from typing import IO, Any

from wmr_drive.runtime.api import CycleSample, StatusSnapshot
from wmr_drive.telemetry import foxglove_schemas as fs
from wmr_drive.telemetry import schema
from wmr_drive.telemetry.foxglove_feed import FoxgloveFeed, Message
from wmr_drive.telemetry.ros2 import stamp_of

PROFILE = ""  # no ROS profile: JSON messages with JSON schemas


class McapUnavailable(Exception):
    """The mcap package is not installed."""


def ns_of(t_s: float) -> int:
    """Nanoseconds of a time in seconds, split as the messages' own stamps are (exact to the ns)."""
    sec, nsec = stamp_of(t_s)
    return sec * 1_000_000_000 + nsec


class McapLog:
    """One MCAP file with every channel registered up front."""

    def __init__(self, out: str | Path | IO[bytes], *, with_truth: bool = False) -> None:
        try:
            from mcap.writer import Writer
        except ImportError:
            raise McapUnavailable("MCAP output needs the mcap package: pip install 'wmr-drive[mcap]'") from None
        self._fh: IO[bytes] | None = open(out, "wb") if isinstance(out, str | Path) else None  # noqa: SIM115
        self._writer = Writer(self._fh if self._fh is not None else out)  # type: ignore[arg-type]
        self._writer.start(profile=PROFILE, library="wmr-drive")
        self._channel_ids: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        for spec in fs.channel_specs(with_truth=with_truth):
            schema_id = self._writer.register_schema(spec.schema_name, "jsonschema", spec.schema_bytes)
            self._channel_ids[spec.topic] = self._writer.register_channel(spec.topic, "json", schema_id)
            self._seq[spec.topic] = 0
        self.messages = 0
        self._closed = False

    def write(self, messages: Iterable[Message], log_time_ns: int, publish_time_ns: int | None = None) -> None:
        for topic, payload in messages:
            self._seq[topic] += 1
            self._writer.add_message(self._channel_ids[topic], log_time=log_time_ns, data=payload,
                                     publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
                                     sequence=self._seq[topic])
            self.messages += 1

    def close(self) -> None:
        """Write the summary and close the file (once)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()  # type: ignore[no-untyped-call]
        finally:
            if self._fh is not None:
                self._fh.close()

    def __enter__(self) -> McapLog:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


class SimulationLog(McapLog):
    """`simulate --log run.mcap`: every cycle, plus status at `status_rate_hz` of robot time and
    on every state change, plus the simulator's true pose (`/truth`)."""

    def __init__(self, out: str | Path | IO[bytes], status: Callable[[], StatusSnapshot], status_rate_hz: float,
                 *, odom_frame: str = "odom", base_frame: str = "base_link") -> None:
        super().__init__(out, with_truth=True)
        self._status = status
        self._status_period_s = 1.0 / status_rate_hz
        self._feed = FoxgloveFeed(odom_frame, base_frame)
        self._next_status_s = -math.inf
        self._last_state: str | None = None
        self._status_seq = 0

    def write_cycle(self, t_s: float, sample: CycleSample, true_pose: tuple[float, float, float]) -> None:
        s = dataclasses.replace(sample, wall_time_s=t_s)  # every stamp in robot time
        t_ns = ns_of(t_s)
        if s.state != self._last_state or t_s >= self._next_status_s - 1e-9:
            # Before the cycle's own messages: a reader takes the state of a cycle from the
            # latest status at or before it.
            self._last_state = s.state
            self._next_status_s = t_s + self._status_period_s
            self._status_seq += 1
            status = schema.status_of(self._status(), t_s, self._status_seq, {})
            self.write([FoxgloveFeed.status_message(status)], t_ns)
        self.write(self._feed.sample_messages(s), t_ns)
        self.write([FoxgloveFeed.truth_message(s, true_pose)], t_ns)


def _float(value: Any) -> float:
    return float(value) if isinstance(value, int | float) else math.nan


def sample_from_parts(pose: Mapping[str, Any], errors: Mapping[str, Any], wheels: Mapping[str, Any],
                      state: str) -> CycleSample:
    """The CycleSample behind one cycle's pose, errors and wheels JSON payloads (for `record`)."""
    right, left = wheels.get("right") or {}, wheels.get("left") or {}
    return CycleSample(
        seq=int(pose.get("seq", 0)), t_s=_float(pose.get("t")), wall_time_s=_float(pose.get("t")),
        x_m=_float(pose.get("x_m")), y_m=_float(pose.get("y_m")), theta_rad=_float(pose.get("theta_rad")),
        v_m_s=_float(pose.get("v_m_s")), omega_rad_s=_float(pose.get("omega_rad_s")),
        x_ref_m=_float(errors.get("x_ref_m")), y_ref_m=_float(errors.get("y_ref_m")),
        theta_ref_rad=_float(errors.get("theta_ref_rad")), along_track_m=_float(errors.get("along_track_m")),
        cross_track_m=_float(errors.get("cross_track_m")), distance_m=_float(errors.get("distance_m")),
        heading_rad=_float(errors.get("heading_rad")),
        v_ref_m_s=_float(errors.get("v_ref_m_s", 0.0)), omega_ref_rad_s=_float(errors.get("omega_ref_rad_s", 0.0)),
        right_cmd_rad_s=_float(right.get("cmd_rad_s")), right_rad_s=_float(right.get("rad_s")),
        right_angle_rad=_float(right.get("angle_rad")), left_cmd_rad_s=_float(left.get("cmd_rad_s")),
        left_rad_s=_float(left.get("rad_s")), left_angle_rad=_float(left.get("angle_rad")), state=state,
    )


class RecordingLog(McapLog):
    """`record ROBOT --out run.mcap`: the joined cycles and every status received."""

    def __init__(self, out: str | Path | IO[bytes], *, odom_frame: str = "odom", base_frame: str = "base_link") -> None:
        super().__init__(out)
        self._feed = FoxgloveFeed(odom_frame, base_frame)
        self.cycles = 0

    def write_parts(self, pose: Mapping[str, Any], errors: Mapping[str, Any], wheels: Mapping[str, Any],
                    state: str, received_ns: int) -> None:
        s = sample_from_parts(pose, errors, wheels, state)
        if not math.isfinite(s.wall_time_s):
            return  # no time stamp: nowhere to put it on the time line
        self.write(self._feed.sample_messages(s), ns_of(s.wall_time_s), received_ns)
        self.cycles += 1

    def write_status(self, payload: bytes, t_s: float, received_ns: int) -> None:
        """A status as received (its own JSON; `t_s` is its `t`)."""
        self.write([(fs.STATUS_TOPIC, payload)], ns_of(t_s), received_ns)
