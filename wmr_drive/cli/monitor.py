"""`wmr-drive monitor`: every live robot's pose, errors, state and loop figures, updated in place.

Robots are found through their liveliness tokens `wmr/<id>/alive` (a liveliness get for the ones
already there, a liveliness subscriber for those that come and go). `--once --json` prints one
snapshot as JSON and exits: 0 when at least one robot was found within --timeout, else 1.
With localization on, each robot's `localization` (monitor_localization.py): the mode and what it
is doing, the probe, re-acquisitions, and the counters that rose since the previous refresh.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any, TextIO

import msgspec
import zenoh

from wmr_drive.cli.monitor_localization import localization_line, localization_view
from wmr_drive.runtime.process import ProcessGuard
from wmr_drive.telemetry.session import (
    ZenohConfigError,
    add_connection_arguments,
    close_session,
    open_cli_session,
    robot_prefix,
)

EXIT_OK = 0
EXIT_NO_ROBOT = 1
EXIT_CONNECT = 4
_TOPICS = ("pose", "errors", "wheels", "status")


@dataclass
class RobotView:
    """What the monitor knows of one robot; payloads are the decoded JSON of each key."""

    robot_id: str
    prefix: str
    alive: bool = True
    last_rx_s: float = 0.0  # monotonic time of the latest sample
    data: dict[str, dict[str, Any]] = field(default_factory=dict)

    def as_json(self) -> dict[str, Any]:
        return {"id": self.robot_id, "prefix": self.prefix, "alive": self.alive,
                **{k: self.data.get(k) for k in _TOPICS}}


class Monitor:
    """Liveliness and telemetry subscriptions feeding a table of RobotView, guarded by a lock."""

    def __init__(self, session: zenoh.Session, prefix: str | None) -> None:
        self._session = session
        self._fixed_prefix = prefix  # one robot; None: every wmr/* robot
        self._lock = threading.Lock()
        self.robots: dict[str, RobotView] = {}
        self._decl: list[Any] = []

    def _pattern(self, leaf: str) -> str:
        return f"{self._fixed_prefix}/{leaf}" if self._fixed_prefix else f"wmr/*/{leaf}"

    def _split(self, key: str, leaf: str) -> tuple[str, str]:
        """(robot id, prefix) of a key `<prefix>/<leaf>`."""
        prefix = key[: -len(leaf) - 1]
        robot_id = prefix.split("/", 1)[1] if prefix.startswith("wmr/") else prefix
        return robot_id, prefix

    def start(self) -> None:
        liveliness = self._session.liveliness()
        self._decl.append(liveliness.declare_subscriber(self._pattern("alive"), self._on_alive, history=True))
        for topic in _TOPICS:
            self._decl.append(self._session.declare_subscriber(self._pattern(topic), self._on_sample(topic)))

    def stop(self) -> None:
        for obj in self._decl:
            with contextlib.suppress(Exception):  # session already closed: nothing to undeclare
                obj.undeclare()
        self._decl.clear()

    def query_alive(self, timeout_s: float) -> None:
        """Ask for the tokens present now (the subscriber's history does too; this one waits)."""
        for reply in self._session.liveliness().get(self._pattern("alive"), timeout=timeout_s):
            if reply.ok is not None:
                self._mark(str(reply.ok.key_expr), alive=True)

    def _mark(self, key: str, alive: bool) -> None:
        robot_id, prefix = self._split(key, "alive")
        with self._lock:
            view = self.robots.get(robot_id)
            if view is None:
                view = self.robots[robot_id] = RobotView(robot_id, prefix)
            view.alive = alive

    def _on_alive(self, sample: zenoh.Sample) -> None:
        self._mark(str(sample.key_expr), alive=sample.kind == zenoh.SampleKind.PUT)

    def _on_sample(self, topic: str) -> Any:
        def callback(sample: zenoh.Sample) -> None:
            try:
                payload = msgspec.json.decode(sample.payload.to_bytes())
            except msgspec.DecodeError:
                return  # not ours, or corrupt: the monitor shows what it can read
            if not isinstance(payload, dict):
                return
            robot_id, prefix = self._split(str(sample.key_expr), topic)
            with self._lock:
                view = self.robots.get(robot_id)
                if view is None:  # telemetry before the token: show it, liveliness will follow
                    view = self.robots[robot_id] = RobotView(robot_id, prefix)
                view.data[topic] = payload
                view.last_rx_s = time.monotonic()

        return callback

    def snapshot(self) -> list[dict[str, Any]]:
        with self._lock:
            return [self.robots[k].as_json() for k in sorted(self.robots)]

    def complete(self) -> bool:
        """True when at least one robot is known and every live one has pose and status."""
        with self._lock:
            live = [v for v in self.robots.values() if v.alive]
            return bool(live) and all("pose" in v.data and "status" in v.data for v in live)

    def any_alive(self) -> bool:
        with self._lock:
            return any(v.alive for v in self.robots.values())


def annotate(robots: list[dict[str, Any]], previous: dict[str, dict[str, int]]) -> None:
    """Add each robot's `localization` view; `previous` (robot id -> counters) is read and updated."""
    for r in robots:
        view = localization_view(r.get("status") or {}, previous.get(r["id"]))
        if view is not None:
            r["localization"] = view
            previous[r["id"]] = view["counters"]


def _num(value: Any, fmt: str) -> str:
    return format(value, fmt) if isinstance(value, int | float) else "-"


def render(robots: list[dict[str, Any]], now_wall_s: float | None = None) -> str:
    """The text table: three to four lines per robot."""
    now = time.time() if now_wall_s is None else now_wall_s
    if not robots:
        return "no robot found (liveliness wmr/*/alive)\n"
    lines: list[str] = []
    for r in robots:
        status = r.get("status") or {}
        pose = r.get("pose") or {}
        err = r.get("errors") or {}
        loop = status.get("loop") or {}
        age = f"{now - pose['t']:.2f} s" if isinstance(pose.get("t"), int | float) else "-"
        lines.append(
            f"{r['id']}  [{'alive' if r['alive'] else 'GONE'}]  state {status.get('state', '-')}"
            f"  controller {status.get('controller', '-')}  link {status.get('link', '-')}"
            f"  fault {status.get('fault') or '-'}"
        )
        for link in status.get("links") or []:
            if link.get("state") != "connected" or link.get("losses"):
                lines.append(f"  link    {link.get('name', '?')}: {link.get('state', '?')}, {link.get('losses', 0)} "
                             f"lost, {link.get('reconnects', 0)} back; last error: {link.get('error') or '-'}")
        lines.append(
            f"  pose    x {_num(pose.get('x_m'), '8.3f')} m  y {_num(pose.get('y_m'), '8.3f')} m"
            f"  θ {_num(pose.get('theta_rad'), '7.3f')} rad  v {_num(pose.get('v_m_s'), '6.3f')} m/s"
            f"  ω {_num(pose.get('omega_rad_s'), '6.3f')} rad/s  seq {pose.get('seq', '-')}  age {age}"
        )
        lines.append(
            f"  errors  along {_num(err.get('along_track_m'), '7.3f')} m"
            f"  cross {_num(err.get('cross_track_m'), '7.3f')} m"
            f"  distance {_num(err.get('distance_m'), '7.3f')} m  heading {_num(err.get('heading_rad'), '7.3f')} rad"
        )
        lines.append(
            f"  loop    {_num(loop.get('rate_hz'), '.1f')} Hz"
            f"  lateness p99 {_num(loop.get('lateness_p99_us'), '.0f')} µs"
            f"  cycle p99 {_num(loop.get('cycle_p99_us'), '.0f')} µs  overruns {_num(loop.get('overruns'), '.0f')}"
        )
        loc = status.get("localization")
        if isinstance(loc, dict):
            lines.append(calibration_line(loc))
            view = r.get("localization") or localization_view(status, None)
            if view is not None:
                lines.append(localization_line(view))
    return "\n".join(lines) + "\n"


def calibration_line(loc: dict[str, Any]) -> str:
    """`status.localization` in one line: mode, each parameter estimated ± sigma (configured), NIS, fixes."""
    geometry = loc.get("geometry") or {}
    parts = [f"  calib   {loc.get('mode', '-')} ({loc.get('source', '-')})"]
    for name, label, fmt in (("right_radius_multiplier", "C_r", ".4f"), ("left_radius_multiplier", "C_l", ".4f"),
                             ("track_half_width_m", "l_a", ".4f")):
        row = geometry.get(name) or {}
        parts.append(f"{label} {_num(row.get('estimated'), fmt)}±{_num(row.get('sigma'), fmt)}"
                     f" (cfg {_num(row.get('configured'), fmt)}){'' if row.get('converged') else '?'}")
    fixes = loc.get("fixes") or {}
    age = loc.get("last_fix_age_s")
    parts.append(f"NIS {_num(loc.get('nis_per_dof_recent'), '.2f')}"
                 f"  fixes {fixes.get('accepted', '-')}/{fixes.get('rejected', '-')}/{fixes.get('too_old', '-')}"
                 f"  age {_num(age, '.2f')} s")
    return "  ".join(parts)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_connection_arguments(parser)
    parser.add_argument("--robot", metavar="ID", default=None, help="only this robot (prefix wmr/ID)")
    parser.add_argument("--prefix", default=None, help="only the robot with this key prefix")
    parser.add_argument("--once", action="store_true", help="print one snapshot and exit")
    parser.add_argument("--json", action="store_true", help="JSON instead of the text table")
    parser.add_argument("--timeout", type=float, default=3.0, metavar="S",
                        help="--once: how long to wait for robots and their data (default 3 s)")
    parser.add_argument("--interval", type=float, default=1.0, metavar="S", help="refresh period (default 1 s)")


def run(args: argparse.Namespace, out: TextIO | None = None) -> int:
    stream = out or sys.stdout
    prefix = robot_prefix(args.robot, args.prefix) if (args.robot or args.prefix) else None
    try:
        session = open_cli_session(args)
    except (ZenohConfigError, zenoh.ZError) as exc:
        print(f"monitor: cannot connect: {exc}", file=sys.stderr)
        return EXIT_CONNECT
    monitor = Monitor(session, prefix)
    try:
        monitor.start()
        if args.once:
            return _once(monitor, args, stream)
        return _live(monitor, args, stream)
    finally:
        monitor.stop()
        close_session(session)


def _once(monitor: Monitor, args: argparse.Namespace, stream: TextIO) -> int:
    deadline_s = time.monotonic() + args.timeout
    monitor.query_alive(min(1.0, args.timeout))
    while time.monotonic() < deadline_s and not monitor.complete():
        time.sleep(0.05)
    robots = monitor.snapshot()
    annotate(robots, {})  # one look: nothing to compare with, nothing rose
    if args.json:
        stream.write(json.dumps({"robots": robots}) + "\n")
    else:
        stream.write(render(robots))
    stream.flush()
    return EXIT_OK if monitor.any_alive() else EXIT_NO_ROBOT


def _live(monitor: Monitor, args: argparse.Namespace, stream: TextIO) -> int:
    with ProcessGuard(crashes=False) as guard:  # a stop signal ends the display cleanly
        stop = guard.stop
        previous: dict[str, dict[str, int]] = {}  # each robot's localization counters at the last refresh
        while not stop.is_set():
            robots = monitor.snapshot()
            annotate(robots, previous)
            if args.json:
                stream.write(json.dumps({"t": time.time(), "robots": robots}) + "\n")
            else:
                stream.write("\x1b[H\x1b[2J" + render(robots))  # cursor home, clear: update in place
            stream.flush()
            stop.wait(max(0.05, args.interval))
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="wmr-drive monitor", description=__doc__)
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
