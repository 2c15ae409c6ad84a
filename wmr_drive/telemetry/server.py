"""Zenoh telemetry publisher, status publisher, command server and liveliness token of the daemon.

The control thread never waits on the network. With `on_control_thread` and a daemon that
offers `sample_call` (the real one, runtime.commands.CoreCommands) the control thread itself
calls `publish_sample` at `rate_hz`, after its cycle's deadline work (no publisher thread, no
wake-up; less CPU but, measured, a later loop on a loaded machine: off by default), its puts
not `express` (one zenoh batch per sample, one wake-up of zenoh's transmit thread): the puts use
congestion control DROP, so a slow or frozen subscriber costs dropped samples, never a blocked
loop (toward a link whose queue is full zenoh waits for room before it drops: the daemon's
session bounds that to 100 µs per put, 1 ms behind a fragmented message, with
`telemetry.session.DAEMON_DEFAULTS`). Otherwise a publisher thread wakes
on `DaemonCommands.sample_event(1 / rate_hz)`, or polls `latest_sample()` on its own absolute
deadlines, with express puts. Payloads are encoded with msgspec. Key space and payloads:
`wmr_drive.telemetry.schema`.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from collections.abc import Callable
from typing import Any

import msgspec
import zenoh

from wmr_drive.runtime.api import CommandError, CycleSample, DaemonCommands
from wmr_drive.telemetry import schema
from wmr_drive.telemetry.counters import Counters
from wmr_drive.telemetry.localization import calibration_handler, fix_callback, localization_of
from wmr_drive.telemetry.ros2_keys import Ros2Settings, cmd_vel_subscriptions
from wmr_drive.telemetry.workers import Workers

log = logging.getLogger(__name__)

JSON = zenoh.Encoding.APPLICATION_JSON
_LOG_EVERY_S = 5.0  # rejected commands and failed puts are logged at most this often per kind
_QueryJob = tuple[Callable[[zenoh.Query], None], zenoh.Query]


class TelemetryServer:
    """Publishes `<prefix>/{pose,errors,wheels,status}`, serves `<prefix>/cmd/*`, holds `<prefix>/alive`.

    `session` is opened and closed by the caller (zenoh_session.open_session/close_session);
    `start()` declares everything and starts the threads, `stop()` undeclares and joins them.
    With `ros2` settings it also speaks ROS 2 on the same session (`ros2_link.Ros2Link`).
    """

    def __init__(
        self,
        commands: DaemonCommands,
        session: zenoh.Session,
        prefix: str,
        rate_hz: float,
        status_rate_hz: float,
        ros2: Ros2Settings | None = None,
        on_control_thread: bool = False,
    ) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0 and math.isfinite(status_rate_hz) and status_rate_hz > 0):
            raise ValueError("rate_hz and status_rate_hz must be positive and finite")
        self._commands = commands
        self._session = session
        self._prefix = prefix.rstrip("/")
        self._period_s = 1.0 / rate_hz
        self._status_period_s = 1.0 / status_rate_hz
        self._ros2 = ros2
        self._ros2_link: Any = None  # a Ros2Link once started
        if ros2 is not None and ros2.cmd_vel:
            json_key = f"{self._prefix}/cmd_vel"
            if any(key == json_key for key, _ in cmd_vel_subscriptions(ros2)):
                raise ValueError(f"the ROS 2 cmd_vel key {json_key} is also the JSON cmd_vel key: "
                                 "give telemetry.ros2.prefix another namespace than the key prefix")
        self._counters = Counters(
            (
                "rejected_commands", "telemetry_dropped", "telemetry_published",
                "commands_handled", "commands_ok", "commands_failed",
            )
        )
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        # An exception escaping a query's handling ends its worker through threading.excepthook:
        # the daemon's safe stop (a thread pool would keep it in a Future nobody reads).
        self._pool: Workers[_QueryJob] = Workers(4, "wmr-cmd", _run_query_job, _drop_query_job)
        self._declared: list[Any] = []  # publishers, queryables, subscriber, token: undeclared in stop()
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._encoder = msgspec.json.Encoder()
        self._status_seq = 0
        self._last_log_s: dict[str, float] = {}
        self._put_max_s = 0.0
        self._wake_publisher: Callable[[], None] = lambda: None
        self._on_control_thread = on_control_thread
        self._express = True
        self._end_sample_calls: Callable[[], None] | None = None  # stops the control thread's calls
        self._last_seq: int | None = None  # the last sample published
        self._last_t_s = 0.0
        self._started = False
        self._token: zenoh.LivelinessToken | None = None

    # --- lifecycle ---------------------------------------------------------------------

    @property
    def prefix(self) -> str:
        return self._prefix

    def start(self) -> None:
        """Declare publishers, queryables, the cmd_vel subscriber and the liveliness token; start threads."""
        if self._started:
            return
        self._started = True
        p = self._prefix
        sample_call = getattr(self._commands, "sample_call", None) if self._on_control_thread else None
        # On the control thread the puts of one sample go in one batch (not express: one wake-up of
        # zenoh's transmit thread); the publisher thread keeps express puts (with it, batching
        # measured no better: docs/performance.md, second round).
        self._express = sample_call is None
        try:
            self._pool.start()
            for name in ("pose", "errors", "wheels", "status"):
                self._publishers[name] = self._declare_publisher(f"{p}/{name}", JSON)
            localization = localization_of(self._commands)  # None unless localization is on
            if localization is not None:
                self._publishers["odom_raw"] = self._declare_publisher(f"{p}/odom_raw", JSON)
                for name in ("fixes_received", "rejected_fixes"):  # in status.counters from the start
                    self._counters.add(name, 0)
            if self._ros2 is not None:
                from wmr_drive.telemetry.ros2_link import Ros2Link

                self._ros2_link = Ros2Link(self._commands, self._session, self._ros2, self._reject_cmd_vel)
                self._ros2_link.start()
            handlers: dict[str, Callable[[bytes | None], dict[str, Any]]] = {
                "trajectory": self._cmd_trajectory,
                "stop": self._cmd_stop,
                "estop": self._cmd_estop,
                "reset": self._cmd_reset,
                "pose": self._cmd_pose,
                "config": self._cmd_config,
                "calibration": calibration_handler(self._commands),
            }
            for name, handler in handlers.items():
                self._declared.append(
                    self._session.declare_queryable(f"{p}/cmd/{name}", self._query_callback(name, handler))
                )
            self._declared.append(self._session.declare_subscriber(f"{p}/cmd_vel", self._on_cmd_vel))
            if localization is not None:
                on_fix = fix_callback(localization, self._counters.add, self._log_limited)
                self._declared.append(self._session.declare_subscriber(f"{p}/fix", on_fix))
            threads: list[tuple[Callable[[], None], str]] = [(self._status_loop, "telemetry-status")]
            if sample_call is None:
                threads.append((self._publish_loop, "telemetry-pub"))
            for thread_target, name in threads:
                thread = threading.Thread(target=thread_target, name=name, daemon=True)
                thread.start()
                self._threads.append(thread)
            if sample_call is not None:
                self._end_sample_calls = sample_call(self._period_s, self._publish_next)
            # Last: the token says "ready", so it appears only once everything is served.
            self._token = self._session.liveliness().declare_token(f"{p}/alive")
        except Exception:
            self.stop()
            raise

    def _declare_publisher(self, key: str, encoding: zenoh.Encoding) -> zenoh.Publisher:
        publisher = self._session.declare_publisher(
            key, encoding=encoding, congestion_control=zenoh.CongestionControl.DROP, express=self._express
        )
        self._declared.append(publisher)
        return publisher

    def stop(self) -> None:
        """Withdraw the token, stop the threads, then undeclare everything else; never raises."""
        self._stop.set()
        self._wake_publisher()
        if self._end_sample_calls is not None:
            self._end_sample_calls()
            self._end_sample_calls = None
        with contextlib.suppress(Exception):
            self._commands.state_changed_event().set()  # wakes the status thread at once
        if self._token is not None:
            self._undeclare(self._token)
            self._token = None
        for thread in self._threads:
            if thread is not threading.current_thread():
                thread.join(timeout=2.0)
        self._threads.clear()
        # Queries still waiting are dropped unanswered (their callers' get() ends); running ones finish.
        self._pool.shutdown()
        for obj in reversed(self._declared):
            self._undeclare(obj)
        self._declared.clear()
        self._publishers.clear()
        if self._ros2_link is not None:
            self._ros2_link.stop()
            self._ros2_link = None

    @staticmethod
    def _undeclare(obj: Any) -> None:
        try:
            obj.undeclare()
        except Exception as exc:  # already undeclared, or the session is closed: nothing to do
            log.debug("undeclare failed: %s", exc)

    def counters(self) -> dict[str, int]:
        """rejected_commands (queries and cmd_vel), telemetry_dropped, telemetry_published,
        commands_handled (queries answered, any outcome), commands_ok, commands_failed."""
        return self._counters.snapshot()

    def put_max_s(self) -> float:
        """The longest single put (all keys) so far, seconds: a blocked put shows here."""
        return self._put_max_s

    # --- publishing ------------------------------------------------------------------------

    def _put(self, name: str, payload: bytes) -> bool:
        publisher = self._publishers.get(name)
        if publisher is None:
            return False
        t0 = time.perf_counter()
        try:
            publisher.put(payload)
        except Exception as exc:  # session closing, or a transport error: count it, carry on
            self._counters.add("telemetry_dropped")
            self._log_limited("put", "telemetry put on %s failed: %s", name, exc)
            return False
        finally:
            elapsed_s = time.perf_counter() - t0
            if elapsed_s > self._put_max_s:
                self._put_max_s = elapsed_s
        return True

    def publish_sample(self, sample: CycleSample) -> None:
        """Encode and put one cycle's pose, errors, wheels (and the ROS 2 messages when enabled)."""
        enc = self._encoder.encode
        put = self._put
        ok = put("pose", enc(schema.pose_of(sample)))
        ok = put("errors", enc(schema.errors_of(sample))) and ok
        ok = put("wheels", enc(schema.wheels_of(sample))) and ok
        if sample.pose_source is not None and "odom_raw" in self._publishers:  # localization on
            ok = put("odom_raw", enc(schema.odom_raw_of(sample))) and ok
        link = self._ros2_link
        if link is not None and not link.publish(sample):
            self._counters.add("telemetry_dropped")
            ok = False
        if ok:
            self._counters.add("telemetry_published")

    def _publish_loop(self) -> None:
        sample_event = getattr(self._commands, "sample_event", None)
        if sample_event is None:
            self._poll_publish_loop()
        else:
            self._event_publish_loop(sample_event(self._period_s))

    def _event_publish_loop(self, ready: threading.Event) -> None:
        """Publish each sample the control thread hands over at rate_hz (it sets `ready` only for
        the cycles this rate wants): one wake-up per publish, as soon as the sample exists."""
        self._wake_publisher = ready.set  # stop() wakes this thread at once
        while not self._stop.is_set():
            if not ready.wait(timeout=0.5):
                continue
            ready.clear()
            sample = self._commands.latest_sample()
            if sample is not None:
                self._publish_next(sample)

    def _publish_next(self, sample: CycleSample) -> None:
        """Publish `sample` unless it is not newer than the last one; count the samples missed in
        between (more than one period since the last publish: a slow put, a stalled process).
        Never raises: on the control thread (sample_call) and the publisher thread alike."""
        if self._stop.is_set():
            return
        try:
            last_seq = self._last_seq
            if last_seq is not None:
                if sample.seq <= last_seq:
                    return
                missed = int((sample.t_s - self._last_t_s) / self._period_s + 0.5) - 1
                if missed > 0:
                    self._counters.add("telemetry_dropped", missed)
            self._last_seq, self._last_t_s = sample.seq, sample.t_s
            self.publish_sample(sample)
        except Exception as exc:  # a bad sample must not kill telemetry: count it as dropped
            self._counters.add("telemetry_dropped")
            self._log_limited("sample", "telemetry publish failed: %s", exc)

    def _poll_publish_loop(self) -> None:
        last_seq: int | None = None
        next_deadline_s = time.monotonic()
        while not self._stop.is_set():
            first_publish = False
            try:
                sample = self._commands.latest_sample()
                if sample is not None and (last_seq is None or sample.seq > last_seq):
                    first_publish = last_seq is None
                    last_seq = sample.seq
                    self.publish_sample(sample)
            except Exception as exc:  # a bad sample must not kill telemetry: count it as dropped
                self._counters.add("telemetry_dropped")
                self._log_limited("sample", "telemetry publish failed: %s", exc)
            next_deadline_s += self._period_s
            now_s = time.monotonic()
            if now_s > next_deadline_s:
                missed = int((now_s - next_deadline_s) / self._period_s) + 1
                if not first_publish:  # the first puts pay for route set-up: not a loss
                    # Fell behind (slow put or a stalled process): the missed periods' samples are lost.
                    self._counters.add("telemetry_dropped", missed)
                next_deadline_s += missed * self._period_s
            self._stop.wait(max(0.0, next_deadline_s - time.monotonic()))

    def _status_loop(self) -> None:
        changed = self._commands.state_changed_event()
        next_deadline_s = time.monotonic()
        while not self._stop.is_set():
            changed.clear()  # before the snapshot: a change during it triggers another publish
            self.publish_status()
            now_s = time.monotonic()
            next_deadline_s += self._status_period_s
            if next_deadline_s < now_s:
                next_deadline_s = now_s + self._status_period_s
            changed.wait(max(0.0, next_deadline_s - now_s))

    def publish_status(self) -> None:
        """Snapshot the daemon's status, add this layer's counters, put it on `<prefix>/status`."""
        try:
            snap = self._commands.status()
            own = self._counters.snapshot()
            extra = {k: own[k] for k in ("rejected_commands", "telemetry_dropped", "commands_handled")}
            extra.update((k, own[k]) for k in ("fixes_received", "rejected_fixes") if k in own)
            self._status_seq += 1
            payload = schema.status_of(snap, time.time(), self._status_seq, extra)
            self._put("status", self._encoder.encode(payload))
        except Exception as exc:
            self._log_limited("status", "status publish failed: %s", exc)

    # --- commands --------------------------------------------------------------------------

    def _query_callback(
        self, name: str, handler: Callable[[bytes | None], dict[str, Any]]
    ) -> Callable[[zenoh.Query], None]:
        def on_query(query: zenoh.Query) -> None:
            # Handled on a small pool, not on Zenoh's callback thread: a reset that waits for the
            # drives to arm must not hold up the next query on the same key.
            try:
                self._pool.submit((handle, query))
            except RuntimeError:  # stopping: the pool takes no more work; the querier sees no reply
                query.drop()  # type: ignore[no-untyped-call]

        def handle(query: zenoh.Query) -> None:
            with query:  # drops the query on exit so the querier's get() finishes at once
                try:
                    payload = query.payload
                    result = handler(payload.to_bytes() if payload is not None else None)
                except schema.RejectedCommand as exc:
                    self._reject(query, name, str(exc))
                except CommandError as exc:  # the daemon refused: counted the same way
                    self._reject(query, name, str(exc) or "rejected by the daemon")
                except Exception as exc:  # a bug in the daemon must still answer the caller
                    log.exception("command %s failed", name)
                    self._counters.add("commands_failed")
                    self._reply_err(query, f"internal error: {type(exc).__name__}: {exc}")
                else:
                    self._counters.add("commands_ok")
                    try:
                        query.reply(query.key_expr, schema.ok_reply(result), encoding=JSON)
                    except Exception as exc:
                        log.warning("reply to %s failed: %s", name, exc)
            self._counters.add("commands_handled")
            self._wake_status()

        return on_query

    def _reject(self, query: zenoh.Query, name: str, reason: str) -> None:
        self._counters.add("rejected_commands")
        self._log_limited(f"reject-{name}", "rejected %s command: %s", name, reason)
        self._reply_err(query, reason)

    def _reply_err(self, query: zenoh.Query, reason: str) -> None:
        try:
            query.reply_err(schema.error_reply(reason), encoding=JSON)
        except Exception as exc:
            log.warning("error reply failed: %s", exc)

    def _wake_status(self) -> None:
        """Publish a status right after every command, so callers see the outcome and the counters."""
        with contextlib.suppress(Exception):
            self._commands.state_changed_event().set()

    def _cmd_trajectory(self, payload: bytes | None) -> dict[str, Any]:
        return self._commands.start_trajectory(schema.decode_trajectory(payload))

    def _cmd_stop(self, payload: bytes | None) -> dict[str, Any]:
        schema.decode_command(payload, schema.Empty, allow_empty=True)
        return self._commands.stop()

    def _cmd_estop(self, payload: bytes | None) -> dict[str, Any]:
        # An e-stop is never refused for a malformed payload: it must stop even a confused caller.
        try:
            schema.decode_command(payload, schema.Empty, allow_empty=True)
        except schema.RejectedCommand as exc:
            self._log_limited("estop", "estop payload ignored: %s", exc)
        return self._commands.estop()

    def _cmd_reset(self, payload: bytes | None) -> dict[str, Any]:
        schema.decode_command(payload, schema.Empty, allow_empty=True)
        return self._commands.reset()

    def _cmd_pose(self, payload: bytes | None) -> dict[str, Any]:
        pose = schema.decode_command(payload, schema.PoseCommand)
        return self._commands.set_pose(pose.x_m, pose.y_m, pose.theta_rad)

    def _cmd_config(self, payload: bytes | None) -> dict[str, Any]:
        schema.decode_command(payload, schema.Empty, allow_empty=True)
        return {"config": self._commands.running_config()}

    def _on_cmd_vel(self, sample: zenoh.Sample) -> None:
        try:
            cmd = schema.decode_command(sample.payload.to_bytes(), schema.CmdVel)
            self._commands.cmd_vel(cmd.v_m_s, cmd.omega_rad_s)
        except (schema.RejectedCommand, CommandError) as exc:
            self._reject_cmd_vel(str(exc))
        except Exception:
            log.exception("cmd_vel failed")

    def _reject_cmd_vel(self, reason: str) -> None:
        """A cmd_vel (JSON or ROS 2) refused: counted, logged at most every few seconds."""
        self._counters.add("rejected_commands")
        self._log_limited("cmd_vel", "rejected cmd_vel: %s", reason)

    def _log_limited(self, kind: str, msg: str, *args: object) -> None:
        now_s = time.monotonic()
        if now_s - self._last_log_s.get(kind, -math.inf) >= _LOG_EVERY_S:
            self._last_log_s[kind] = now_s
            log.warning(msg, *args)


def _run_query_job(job: _QueryJob) -> None:
    handle, query = job
    handle(query)


def _drop_query_job(job: _QueryJob) -> None:
    with contextlib.suppress(Exception):  # stop() never raises
        job[1].drop()  # type: ignore[no-untyped-call]  # the querier's get() ends at once, unanswered
