"""`wmr-drive commission`: a guided check of the robot in a config, within its limits, ending with the corrections.

  wmr-drive commission --config FILE [--on-floor] [--live] [--yes] [--json] [--write OUT.yaml]
                       [--twin OUT.yaml] [--report DIR] [--log FILE] [--no-dynamics]

Bring-up as `run` does (both drives found and armed, their state and errors shown). On blocks
(the default) each drive spins its wheel slowly forward and the operator answers on stdin which
wheel turned and which way; on the floor (`--on-floor`: localization on and a fix source with a
heading) small guarded moves inside a 1 m box judged from the fixes. Then the dynamics steps.
A config with a `sim` section runs in lock-step against its simulator (deterministic, fast);
without one, or with `--live`, the robot in real time (the daemon must not be running).
Exit codes: 0 the session ran to its end; 1 a finding stopped it (nothing changed); 2 usage,
config or the operator's input; 3 aborted (fault, e-stop, bring-up, fixes lost). Every ending
sends zero and disables both drives.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgspec
import yaml

from wmr_drive.config import Config, ConfigError, apply_overrides, check_localization, load, to_builtins
from wmr_drive.tools.commission.changes import apply_changes, gear_changes, track_change, wiring_changes
from wmr_drive.tools.commission.findings import Finding
from wmr_drive.tools.commission.procedure import InputEnded, Robot, SessionResult, run_blocks
from wmr_drive.tools.commission.robot import LiveRobot, LockstepRobot, RunAborted, drive_info

__all__ = ["add_arguments", "run", "session"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", required=True, help="robot config YAML file")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY.PATH=VALUE",
                        help="override a config value (parsed as YAML)")
    parser.add_argument("--on-floor", action="store_true",
                        help="on the floor, judged from pose fixes (localization on, a fix source with heading)")
    parser.add_argument("--live", action="store_true",
                        help="drive the config's robot in real time even with a `sim` section (its embedded simulator)")
    parser.add_argument("--no-dynamics", action="store_true", help="skip the dynamics steps")
    parser.add_argument("--yes", action="store_true", help="write --write OUT.yaml without asking")
    parser.add_argument("--json", action="store_true", help='print {"findings", "changes", "dynamics"} as JSON')
    parser.add_argument("--write", metavar="OUT.yaml", help="the config with the changes applied")
    parser.add_argument("--twin", metavar="OUT.yaml",
                        help="a simulator config of this robot (corrected config, identified dynamics)")
    parser.add_argument("--report", metavar="DIR", help="the summary, the JSON and one PNG per wheel")
    parser.add_argument("--log", metavar="FILE", help="the CSV of `simulate` for the whole session")


def raw_document(path: str, overrides: list[str]) -> dict[str, Any]:
    """The config file as a document, with the --set overrides (what was commissioned)."""
    with open(path, encoding="utf-8") as fh:
        raw = yaml.safe_load(fh) or {}
    return apply_overrides(raw, overrides)


def session_config(cfg: Config, on_floor: bool, live: bool, source: str) -> Config:
    """The config the session runs: on the floor localization on, and in lock-step a simulated fix
    source with a heading; ConfigError otherwise (before anything is armed)."""
    if not on_floor:
        return cfg
    on = msgspec.structs.replace(cfg, localization=msgspec.structs.replace(cfg.localization, enabled=True))
    try:
        check_localization(on)
    except ValueError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    if live:
        return on
    fixes = None if cfg.sim is None else cfg.sim.pose_fixes
    if fixes is None or fixes.sigma_theta_rad is None:
        raise ConfigError(f"{source}: sim.pose_fixes.sigma_theta_rad: --on-floor judges turns from the fixes' "
                          "heading; the simulated source needs one (e.g. --set 'sim.pose_fixes={rate_hz: 10, "
                          "sigma_xy_m: 0.002, sigma_theta_rad: 0.002}')")
    return on


def _changes(result: SessionResult, cfg: Config) -> dict[str, Any]:
    if result.roles is None or result.stopped:
        return {}
    doc = to_builtins(cfg)
    changes = wiring_changes(result.roles, doc["drives"])
    g = result.geometry
    if g is not None:
        changes.update(gear_changes({"right": g.right_scale, "left": g.left_scale}, result.roles, doc["drives"],
                                    doc["robot"]))
        changes.update(track_change(g.track_half_width_m, doc["robot"]))
    return changes


def session(robot: Robot, cfg: Config, *, on_floor: bool, dynamics: bool, ask: Callable[[str], str],
            say: Callable[[str], None], result: SessionResult | None = None) -> SessionResult:
    """Bring-up, then blocks or floor, then the dynamics; the findings and the changes, in `result`
    as they come (so that an abort keeps what was found before it; the changes are made last)."""
    drives = to_builtins(cfg)["drives"]
    if result is None:
        result = SessionResult()
    result.directions = {w: int(drives[w].get("direction", 1)) for w in ("right", "left")}
    robot.arm(cfg.safety.arm_timeout_s + 1.0)
    result.drives = drive_info(robot.core)
    volts = robot.bus_voltages()
    for name, info in result.drives.items():
        info["bus_voltage"] = bus_voltage_text(name in volts, volts.get(name))
        say(f"{name} drive armed: state {info.get('state')}, error {info.get('error')}, "
            f"{info['bus_voltage']}{'; ' + info['info'] if info.get('info') else ''}")
    guard: Callable[[], Any] = _no_guard
    if on_floor:
        from wmr_drive.tools.commission.floor_run import run_floor

        guard = run_floor(robot, result, say)
    else:
        run_blocks(robot, result, ask, say)
    if dynamics and not result.stopped:
        from wmr_drive.tools.commission.dynamics_run import run_dynamics

        types = {w: str(drives[w].get("type")) for w in ("right", "left")}
        run_dynamics(robot, result, types, say, guard=guard)
    result.changes = _changes(result, cfg)
    return result


LOW_BUS_VOLTAGE_V = 12.0  # below this an ODrive board is out of its specified supply range [V]


def bus_voltage_text(asked: bool, volts: float | None) -> str:
    """The bring-up line's bus voltage: the reading (a warning when low), no answer, or not reported."""
    if not asked:
        return "bus voltage not reported by this drive type"
    if volts is None:
        return "bus voltage: no answer to Get_Bus_Voltage_Current"
    low = f" (LOW: below {LOW_BUS_VOLTAGE_V:g} V; check the supply)" if volts < LOW_BUS_VOLTAGE_V else ""
    return f"bus {volts:.1f} V{low}"


def _no_guard() -> None:
    return None


def _confirm(path: str, ask: Callable[[str], str]) -> bool:
    try:
        return ask(f"write the corrected config to {path}? [y/N] ").strip().lower() in ("y", "yes")
    except EOFError:
        return False


def _write_outputs(args: argparse.Namespace, result: SessionResult, raw: dict[str, Any],
                   ask: Callable[[str], str]) -> None:
    corrected = apply_changes(raw, result.changes)
    if args.write and not result.stopped and (args.yes or (not args.json and _confirm(args.write, ask))):
        Path(args.write).write_text(yaml.safe_dump(corrected, sort_keys=False), encoding="utf-8")
        if not args.json:
            print(f"corrected config written to {args.write}")
    if args.twin and result.dynamics:
        from wmr_drive.tools.identify.twin import twin_config

        twin = twin_config(corrected, result.dynamics)
        twin["sim"].pop("wiring", None)  # the twin is built as the corrected config believes
        Path(args.twin).write_text(yaml.safe_dump(twin, sort_keys=False), encoding="utf-8")


def ask_stdin(prompt: str) -> str:
    """One line from stdin, the prompt on stderr (stdout carries the result, e.g. --json); EOFError at its end."""
    print(prompt, end="", file=sys.stderr, flush=True)
    line = sys.stdin.readline()
    if not line:
        raise EOFError
    print(line.strip(), file=sys.stderr, flush=True)  # echoed: a piped answer shows in the transcript
    return line


def run(args: argparse.Namespace, ask: Callable[[str], str] = ask_stdin) -> int:
    from wmr_drive.tools.calibrate.command import quiet_drivers
    from wmr_drive.tools.commission.report import result_json, summary, write_log, write_report

    quiet_drivers(args)
    cfg = load(args.config, args.overrides)
    raw = raw_document(args.config, args.overrides)
    live = args.live or cfg.sim is None
    run_cfg = session_config(cfg, args.on_floor, live, args.config)
    mode = "on the floor" if args.on_floor else "on blocks"

    def say(text: str) -> None:
        print(text, file=sys.stderr, flush=True)

    robot: Any = LiveRobot(run_cfg, fixes=args.on_floor) if live else LockstepRobot(run_cfg)
    code = 0
    try:
        with robot:
            result = SessionResult()
            try:
                session(robot, run_cfg, on_floor=args.on_floor, dynamics=not args.no_dynamics, ask=ask, say=say,
                        result=result)
            except RunAborted as exc:
                result.changes = {}
                result.add(Finding("aborted", None, f"{exc}; the robot was stopped", stop=True))
                code = 3
            except InputEnded as exc:
                raise ConfigError(f"commission: {exc}; the robot was stopped, nothing changed") from None
    finally:
        if args.log:
            write_log(args.log, robot.records, _log_extra(run_cfg))
    if code == 0 and result.stopped:
        code = 1
    print(json.dumps(result_json(result), indent=2) if args.json else summary(result, mode))
    if args.report:
        write_report(args.report, result, mode, robot.records, robot.period_s)
    _write_outputs(args, result, raw, ask)
    return code


def _log_extra(cfg: Config) -> Any:
    if not cfg.localization.enabled:
        return None
    from wmr_drive.cli import localization_setup as loc_setup

    return loc_setup.LOCALIZATION_CSV_COLUMNS, loc_setup.csv_extra
