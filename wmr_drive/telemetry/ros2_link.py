"""ROS 2 over Zenoh for the TelemetryServer: odom, tf, joint_states out; cmd_vel in.

Publishing happens on the server's publisher thread (the same hand-off as the JSON keys: the
control thread only swaps its sample reference); puts use congestion control DROP. A cmd_vel
arrives on a Zenoh callback thread, is decoded and checked here (`ros2.decode_cmd_vel`) and
goes through `DaemonCommands.cmd_vel`, the same call as the JSON cmd_vel: same limits, same
state rules, same timeout. Rejections (bad CDR, refused by the daemon) are reported through
`on_reject(reason)`, which the server counts in `rejected_commands`.
"""

from __future__ import annotations

import contextlib
import logging
import threading
from collections.abc import Callable
from typing import Any

import zenoh

from wmr_drive.runtime.api import CommandError, CycleSample, DaemonCommands
from wmr_drive.telemetry import ros2
from wmr_drive.telemetry import ros2_keys as keys
from wmr_drive.telemetry.cdr import CdrError

log = logging.getLogger(__name__)

CDR = zenoh.Encoding.APPLICATION_CDR
_Encoder = Callable[[CycleSample, ros2.MessageOptions], bytes]


class _Outlet:
    """One ROS publisher: its Zenoh publisher and, for rmw_zenoh, its gid and sequence number."""

    def __init__(self, publisher: zenoh.Publisher, encode: _Encoder, gid: bytes | None) -> None:
        self.publisher = publisher
        self.encode = encode
        self.gid = gid
        self.seq = 0


class Ros2Link:
    """Declares the ROS 2 publishers, cmd_vel subscribers and (rmw_zenoh) graph tokens on `session`."""

    def __init__(
        self,
        commands: DaemonCommands,
        session: zenoh.Session,
        settings: keys.Ros2Settings,
        on_reject: Callable[[str], None],
    ) -> None:
        self._commands = commands
        self._session = session
        self._s = settings
        self._on_reject = on_reject
        self._outlets: dict[str, _Outlet] = {}
        self._declared: list[Any] = []  # subscribers and tokens, undeclared in stop()
        self._lock = threading.Lock()
        self.received = 0  # cmd_vel samples that reached the daemon

    def published_keys(self) -> dict[str, str]:
        """ROS topic -> Zenoh key, for logs and tests."""
        return {topic: str(o.publisher.key_expr) for topic, o in self._outlets.items()}

    def start(self) -> None:
        s = self._s
        rmw = s.key_layout == "rmw_zenoh"
        zid = str(self._session.info.zid()) if rmw else ""
        if rmw:
            self._token(keys.node_token(s, zid))
        outputs: list[tuple[str, str, _Encoder]] = [("odom", ros2.ODOMETRY, ros2.encode_odometry)]
        if s.publish_tf:
            outputs.append(("tf", ros2.TF_MESSAGE, ros2.encode_tf))
        outputs.append(("joint_states", ros2.JOINT_STATE, ros2.encode_joint_state))
        entity_id = 0
        for topic, type_name, encode in outputs:
            key = keys.topic_key(s, topic, type_name)
            publisher = self._session.declare_publisher(
                key, encoding=CDR, congestion_control=zenoh.CongestionControl.DROP, express=True
            )
            gid = None
            if rmw:
                entity_id += 1
                token = keys.endpoint_token(s, zid, entity_id, True, topic, type_name)
                gid = keys.gid_of(token)
                self._token(token)
            self._outlets[topic] = _Outlet(publisher, encode, gid)
        subscriptions = keys.cmd_vel_subscriptions(s) if s.cmd_vel else []
        log.info("ROS 2 over Zenoh (%s key layout): publishing %s; cmd_vel %s", s.key_layout,
                 ", ".join(str(o.publisher.key_expr) for o in self._outlets.values()),
                 "on " + ", ".join(key for key, _ in subscriptions) if subscriptions else "not subscribed")
        for key, kind in subscriptions:
            self._declared.append(self._session.declare_subscriber(key, self._cmd_vel_callback(kind)))
            if rmw:
                entity_id += 1
                type_name = ros2.TWIST if kind == "twist" else ros2.TWIST_STAMPED
                self._token(keys.endpoint_token(s, zid, entity_id, False, "cmd_vel", type_name))

    def _token(self, key: str) -> None:
        self._declared.append(self._session.liveliness().declare_token(key))

    def stop(self) -> None:
        """Undeclare everything; never raises."""
        for obj in [*reversed(self._declared), *(o.publisher for o in self._outlets.values())]:
            with contextlib.suppress(Exception):  # already undeclared, or the session is closed
                obj.undeclare()
        self._declared.clear()
        self._outlets.clear()

    def publish(self, sample: CycleSample) -> bool:
        """Put this cycle's odom, tf and joint_states; False if any put failed."""
        opts = self._s.messages
        ok = True
        stamp_ns = None
        for outlet in self._outlets.values():
            payload = outlet.encode(sample, opts)
            try:
                if outlet.gid is None:
                    outlet.publisher.put(payload)
                else:
                    if stamp_ns is None:
                        sec, nanosec = ros2.stamp_of(sample.wall_time_s)
                        stamp_ns = sec * 1_000_000_000 + nanosec
                    outlet.seq += 1
                    outlet.publisher.put(payload, attachment=keys.attachment(outlet.seq, stamp_ns, outlet.gid))
            except Exception as exc:  # session closing, or a transport error: the server counts it
                log.debug("ROS 2 put failed: %s", exc)
                ok = False
        return ok

    def _cmd_vel_callback(self, kind: ros2.CmdVelType) -> Callable[[zenoh.Sample], None]:
        def on_sample(sample: zenoh.Sample) -> None:
            try:
                v_m_s, omega_rad_s = ros2.decode_cmd_vel(sample.payload.to_bytes(), kind)
                self._commands.cmd_vel(v_m_s, omega_rad_s)
            except CdrError as exc:
                self._on_reject(f"ROS 2 cmd_vel: {exc}")
            except CommandError as exc:
                self._on_reject(f"ROS 2 cmd_vel: {exc}")
            except Exception:
                log.exception("ROS 2 cmd_vel failed")
            else:
                with self._lock:
                    self.received += 1

        return on_sample
