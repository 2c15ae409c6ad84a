"""`wmr-drive send ROBOT COMMAND`: one command to a robot's queryable, the reply printed as JSON.

Commands: ``trajectory JSON`` (JSON text, ``@file`` or ``-`` for stdin), ``stop``, ``estop``,
``reset``, ``pose X Y THETA`` (m, m, rad), ``config``, ``calibration`` (the estimated geometry
as a YAML snippet for the robot config; localization on); and ``cmd_vel V OMEGA`` (m/s,
rad/s), a put with no reply. Exit codes: 0 ok reply, 1 error reply, 2 bad local input, 3 no reply within
--timeout (robot absent, or the query denied by access control), 4 cannot connect.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import zenoh

from wmr_drive.telemetry.session import (
    ZenohConfigError,
    add_connection_arguments,
    close_session,
    open_cli_session,
    robot_prefix,
)

EXIT_OK = 0
EXIT_ERROR_REPLY = 1
EXIT_BAD_INPUT = 2
EXIT_NO_REPLY = 3
EXIT_CONNECT = 4
JSON = zenoh.Encoding.APPLICATION_JSON


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_connection_arguments(parser)
    parser.add_argument("--prefix", default=None, help="key prefix instead of wmr/ROBOT")
    parser.add_argument("--timeout", type=float, default=3.0, metavar="S", help="reply timeout (default 3 s)")
    parser.add_argument("robot", metavar="ROBOT", help="robot id (key prefix wmr/ROBOT)")
    sub = parser.add_subparsers(dest="send_command", metavar="COMMAND", required=True)
    traj = sub.add_parser("trajectory", help="start a trajectory")
    traj.add_argument("spec", metavar="JSON", help="trajectory JSON text, @FILE, or - for stdin")
    for name, text in (("stop", "decelerate to standstill and hold"), ("estop", "emergency stop"),
                       ("reset", "clear FAULT/ESTOP"), ("config", "print the running config"),
                       ("calibration", "print the estimated wheel multipliers and track as a config snippet")):
        sub.add_parser(name, help=text)
    pose = sub.add_parser("pose", help="reset odometry to a pose")
    pose.add_argument("x_m", type=float, metavar="X", help="x of the new pose [m]")
    pose.add_argument("y_m", type=float, metavar="Y", help="y of the new pose [m]")
    pose.add_argument("theta_rad", type=float, metavar="THETA", help="heading of the new pose [rad]")
    vel = sub.add_parser("cmd_vel", help="one teleoperation setpoint (put, no reply)")
    vel.add_argument("v_m_s", type=float, metavar="V", help="body linear speed [m/s]")
    vel.add_argument("omega_rad_s", type=float, metavar="OMEGA", help="body angular speed [rad/s]")


def _read_spec(text: str) -> str:
    if text == "-":
        return sys.stdin.read()
    if text.startswith("@"):
        return Path(text[1:]).read_text(encoding="utf-8")
    return text


def build_payload(args: argparse.Namespace) -> bytes:
    """The JSON body of the command; raises ValueError for local input errors."""
    payload: Any
    if args.send_command == "trajectory":
        try:
            payload = json.loads(_read_spec(args.spec))
        except OSError as exc:
            raise ValueError(f"cannot read {args.spec}: {exc.strerror}") from None
        except json.JSONDecodeError as exc:
            raise ValueError(f"trajectory is not valid JSON: {exc}") from None
    elif args.send_command == "pose":
        payload = {"x_m": args.x_m, "y_m": args.y_m, "theta_rad": args.theta_rad}
    elif args.send_command == "cmd_vel":
        payload = {"v_m_s": args.v_m_s, "omega_rad_s": args.omega_rad_s}
    else:
        payload = {}
    try:
        return json.dumps(payload, allow_nan=False).encode()
    except ValueError:
        raise ValueError("numbers must be finite (no nan or inf)") from None


def run(args: argparse.Namespace) -> int:
    try:
        payload = build_payload(args)
    except ValueError as exc:
        print(f"send: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    prefix = robot_prefix(args.robot, args.prefix)
    try:
        session = open_cli_session(args)
    except (ZenohConfigError, zenoh.ZError) as exc:
        print(f"send: cannot connect: {exc}", file=sys.stderr)
        return EXIT_CONNECT
    try:
        if args.send_command == "cmd_vel":
            session.put(f"{prefix}/cmd_vel", payload, encoding=JSON)
            print(json.dumps({"ok": True, "sent": f"{prefix}/cmd_vel"}))
            return EXIT_OK
        render = calibration_yaml if args.send_command == "calibration" else None
        return _query(session, f"{prefix}/cmd/{args.send_command}", payload, args.timeout, render)
    finally:
        close_session(session)


def _query(session: zenoh.Session, key: str, payload: bytes, timeout_s: float,
           render: Callable[[dict[str, Any], str], str] | None = None) -> int:
    for reply in session.get(key, payload=payload, encoding=JSON, timeout=timeout_s):
        if reply.ok is not None:
            text = reply.ok.payload.to_string()
            print(render(json.loads(text), key) if render is not None else text)
            return EXIT_OK
        if reply.err is not None:
            print(reply.err.payload.to_string())
            return EXIT_ERROR_REPLY
    print(json.dumps({"ok": False, "error": f"no reply on {key} within {timeout_s:g} s"}))
    return EXIT_NO_REPLY


def calibration_yaml(reply: dict[str, Any], key: str) -> str:
    """The `cmd/calibration` reply as YAML to paste under `robot:`; unconverged estimates stay configured."""
    geometry = reply.get("geometry")
    if not isinstance(geometry, dict):
        return f"# {key}: no estimate yet (no fix accepted)"
    nis = reply.get("nis_per_dof")
    lines = [f"# {key}: mode {reply.get('mode')}, {reply.get('accepted_fixes')} fixes accepted, NIS/dof "
             f"{nis:.2f}" if isinstance(nis, float) else f"# {key}: mode {reply.get('mode')}",
             "# Paste into the robot config; an estimate above its sigma threshold keeps the configured value.",
             "robot:"]
    for name in ("right_radius_multiplier", "left_radius_multiplier", "track_half_width_m"):
        row = geometry.get(name) or {}
        est, conf, sigma = row.get("estimated"), row.get("configured"), row.get("sigma")
        if not isinstance(est, float) or not isinstance(sigma, float):
            continue
        rel = 100.0 * sigma / est if est else float("nan")
        if row.get("converged"):
            lines.append(f"  {name}: {est:.5f}  # sigma {rel:.2f} %, configured {conf}")
        else:
            lines.append(f"  {name}: {conf}  # estimate {est:.5f} not converged (sigma {rel:.2f} %)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="wmr-drive send", description=__doc__)
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
