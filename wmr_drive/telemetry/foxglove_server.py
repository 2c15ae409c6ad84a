"""The Foxglove WebSocket server of the daemon (foxglove-sdk), beside the Zenoh telemetry.

Same hand-off as Zenoh: the control thread only swaps its latest-sample reference; one thread
here polls it at `rate_hz` on absolute deadlines, builds the channels' messages
(`foxglove_feed`) and logs them to the SDK, whose server queues a bounded backlog per client and
drops the oldest messages when a client does not read: a stalled viewer costs messages, never a
wait. Status goes out at `status_rate_hz` and at once when the sample's state changes. A client
that subscribes to a path channel gets the whole path again (`FoxgloveFeed.replay`).

foxglove-sdk is optional (`pip install 'wmr-drive[foxglove]'`); it is imported in `start()`.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from typing import Any

from wmr_drive.runtime.api import CycleSample, DaemonCommands
from wmr_drive.telemetry import foxglove_schemas as fs
from wmr_drive.telemetry import schema
from wmr_drive.telemetry.foxglove_feed import FoxgloveFeed, Message
from wmr_drive.telemetry.ros2 import stamp_of

log = logging.getLogger(__name__)
_PATH_TOPICS = (fs.REFERENCE_PATH_TOPIC, fs.DRIVEN_PATH_TOPIC)
_LOG_EVERY_S = 5.0  # a failing publish is logged at most this often


class FoxgloveUnavailable(Exception):
    """foxglove-sdk is not installed."""


def _ns(t_s: float) -> int:
    sec, nsec = stamp_of(t_s)
    return sec * 1_000_000_000 + nsec


class FoxgloveServer:
    """Serves the channels of `foxglove_schemas.channel_specs()` on ws://host:port."""

    def __init__(self, commands: DaemonCommands, host: str, port: int, rate_hz: float, status_rate_hz: float, *,
                 odom_frame: str = "odom", base_frame: str = "base_link", name: str = "wmr-drive") -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0 and math.isfinite(status_rate_hz) and status_rate_hz > 0):
            raise ValueError("rate_hz and status_rate_hz must be positive and finite")
        self._commands = commands
        self._host, self._port, self._name = host, port, name
        self._period_s = 1.0 / rate_hz
        self._status_period_s = 1.0 / status_rate_hz
        self._feed = FoxgloveFeed(odom_frame, base_frame)
        self._channels: dict[str, Any] = {}
        self._server: Any = None
        self._context: Any = None
        self._stop = threading.Event()
        self._replay = threading.Event()
        self._thread: threading.Thread | None = None
        self._status_seq = 0
        self.published = 0  # samples handed to the SDK
        self.log_max_s = 0.0  # the longest single Channel.log call: a blocking sink shows here

    @property
    def port(self) -> int:
        """The port actually bound (the configured one, or the system's pick for 0)."""
        return int(self._server.port) if self._server is not None else self._port

    def start(self) -> None:
        """Create the channels, bind the server, start the publisher thread."""
        try:
            import foxglove
            from foxglove.websocket import ServerListener
        except ImportError:
            raise FoxgloveUnavailable("the Foxglove server needs foxglove-sdk: "
                                      "pip install 'wmr-drive[foxglove]'") from None
        # Held for the server's lifetime: a collected context closes its channels.
        self._context = context = foxglove.Context()
        for spec in fs.channel_specs():
            self._channels[spec.topic] = foxglove.Channel(spec.topic, schema=spec.schema, context=context)
        replay = self._replay

        class Listener(ServerListener):
            def on_subscribe(self, client: Any, channel: Any) -> None:
                if channel.topic in _PATH_TOPICS:
                    replay.set()  # sent by the publisher thread: the feed is not shared across threads

        self._server = foxglove.start_server(name=self._name, host=self._host, port=self._port, context=context,
                                             server_listener=Listener())
        self._thread = threading.Thread(target=self._loop, name="foxglove-pub", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread and the server, close the channels; never raises."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        if self._server is not None:
            with contextlib.suppress(Exception):
                self._server.stop()
            self._server = None
        for channel in self._channels.values():
            with contextlib.suppress(Exception):
                channel.close()
        self._channels.clear()
        self._context = None

    def _log(self, messages: list[Message], log_time_ns: int) -> None:
        for topic, payload in messages:
            t0 = time.perf_counter()
            self._channels[topic].log(payload, log_time=log_time_ns)
            self.log_max_s = max(self.log_max_s, time.perf_counter() - t0)

    def publish_sample(self, sample: CycleSample) -> None:
        t_ns = _ns(sample.wall_time_s)
        self._log(self._feed.sample_messages(sample), t_ns)
        if self._replay.is_set():
            self._replay.clear()
            self._log(self._feed.replay(), t_ns)
        self.published += 1

    def publish_status(self) -> None:
        now_s = time.time()
        self._status_seq += 1
        status = schema.status_of(self._commands.status(), now_s, self._status_seq, {})
        self._log([self._feed.status_message(status)], _ns(now_s))

    def _loop(self) -> None:
        last_seq: int | None = None
        last_state: str | None = None
        deadline_s = next_status_s = time.monotonic()
        last_warning_s = -math.inf
        while not self._stop.is_set():
            try:
                sample = self._commands.latest_sample()
                if sample is not None and (last_seq is None or sample.seq > last_seq):
                    last_seq = sample.seq
                    self.publish_sample(sample)
                state = sample.state if sample is not None else None
                if state != last_state or time.monotonic() >= next_status_s:
                    last_state = state
                    next_status_s = time.monotonic() + self._status_period_s
                    self.publish_status()
            except Exception as exc:  # a bad sample or a closing server must not kill the thread
                if time.monotonic() - last_warning_s >= _LOG_EVERY_S:
                    last_warning_s = time.monotonic()
                    log.warning("foxglove publish failed: %s", exc)
            deadline_s += self._period_s
            now_s = time.monotonic()
            if deadline_s < now_s:  # fell behind (a stalled process): skip the missed periods
                deadline_s = now_s
            self._stop.wait(max(0.0, deadline_s - now_s))
