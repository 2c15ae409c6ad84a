"""`wmr-drive` command line: the only place that reads a config file and builds the objects.

Sub-commands: run, simulate, sim, check-config (plus monitor, send, record where present).
Exit codes: 0 success, 2 config or usage error (nothing was sent to any motor), 3 drives failed
to arm at start-up, 4 run-time error (an unhandled exception in any thread of the daemon: the
drives were sent zero and IDLE first). A stop signal (TERM, INT, HUP, QUIT) ends `run` with 0.
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import sys
from collections.abc import Sequence
from typing import Any

from wmr_drive import __version__
from wmr_drive.config import Config, ConfigError, load

log = logging.getLogger("wmr_drive")

EXIT_CONFIG = 2
EXIT_ARMING = 3
EXIT_RUNTIME = 4

# Optional sub-commands living in their own modules, each with add_arguments(parser) and run(args) -> int.
_PLUGIN_COMMANDS = {
    "monitor": ("wmr_drive.cli.monitor", "show live robots: pose, errors, state and loop figures"),
    "send": ("wmr_drive.cli.send", "send a command to a robot and print the reply"),
    "record": ("wmr_drive.cli.record", "record a robot's telemetry to CSV"),
    "bench": ("wmr_drive.tools.bench.command", "measure loop timing, CPU, telemetry latency and simulation speed"),
    "paper": ("wmr_drive.tools.paper.command", "rerun the paper's experiments and write a report"),
    "plot": ("wmr_drive.tools.plot", "plot a simulate or record CSV"),
    "calibrate": ("wmr_drive.tools.calibrate.command",
                  "calibrate the odometry: UMBmark without fixes (umbmark) or a guided run with pose fixes (fixes)"),
    "identify": ("wmr_drive.tools.identify.command",
                 "fit each wheel's dead time, time constant and gain from a recorded run (CSV or MCAP)"),
    "scan": ("wmr_drive.tools.scan.command", "list what is on the bus (ODrive, CiA 402, RoboClaw), changing nothing"),
    "commission": ("wmr_drive.tools.commission.command",
                   "check a robot's wiring, scales and dynamics (on blocks or on the floor) and correct its config"),
}


_BUILTIN_COMMANDS = ("run", "simulate", "sim", "check-config")


def _add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", required=True, help="robot config YAML file")
    p.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="KEY.PATH=VALUE",
        help="override a config value (parsed as YAML), e.g. --set control.controller=kanayama",
    )


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The CLI's parser; with `command` (the sub-command about to run) only that one of the plugin
    modules is imported: the others (bench, paper, plot: numpy and more) would cost every run and
    every simulation a few hundred milliseconds of imports. Without it, all of them (for --help)."""
    parser = argparse.ArgumentParser(
        prog="wmr-drive",
        description="Drive-bridge daemon for differential-drive wheeled mobile robots: CAN/serial drives, "
        "100 Hz position control with dead reckoning, Zenoh telemetry, and a simulated robot.",
    )
    parser.add_argument("--version", action="version", version=f"wmr-drive {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="run the daemon in real time")
    _add_config_args(p)
    p.add_argument("--trajectory", help="trajectory JSON to start as soon as the drives are armed")
    p.add_argument("--can-log", help="record every CAN frame (.asc, .blf, .log, .csv)")
    p.add_argument("--no-telemetry", action="store_true", help="do not open a Zenoh session")

    p = sub.add_parser("simulate", help="run the daemon against the simulated robot in lock-step, as fast as possible")
    _add_config_args(p)
    p.add_argument("--trajectory", required=True, help="trajectory JSON")
    p.add_argument("--duration", type=float, required=True, help="robot time to simulate [s]")
    p.add_argument("--log", help="CSV file, one row per control cycle")
    p.add_argument("--can-log", help="record every CAN frame (.asc, .blf, .log, .csv)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--state-file", help="localization: start from the calibration saved in this file and save it "
                   "at the end (default: neither read nor written)")

    p = sub.add_parser("sim", help="run the simulated robot in real time behind a socketcand hub")
    _add_config_args(p)

    p = sub.add_parser("check-config", help="validate a config file: prints OK or the errors")
    p.add_argument("file", help="robot config YAML file")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="override a config value (parsed as YAML) before validating")

    for name, (module, help_text) in _PLUGIN_COMMANDS.items():
        if command is not None and name != command:
            continue
        try:
            mod = importlib.import_module(module)
        except ImportError:
            continue
        p = sub.add_parser(name, help=help_text)
        mod.add_arguments(p)
        p.set_defaults(plugin=mod)
    return parser


def _load_config(args: argparse.Namespace) -> Config:
    return load(args.config, args.overrides)


def _parse_trajectory_arg(text: str) -> dict[str, Any]:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"--trajectory: not valid JSON: {exc}") from None
    if not isinstance(value, dict):
        raise ConfigError("--trajectory: expected a JSON object such as {\"kind\": \"line\", ...}")
    return value


def cmd_check_config(args: argparse.Namespace) -> int:
    cfg = load(args.file, args.overrides)
    del cfg
    print(f"{args.file}: OK")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from wmr_drive.cli import app

    cfg = _load_config(args)
    trajectory = _parse_trajectory_arg(args.trajectory) if args.trajectory else None
    return app.run_daemon(cfg, trajectory=trajectory, can_log=args.can_log,
                          telemetry=not args.no_telemetry, config_path=args.config)


def cmd_simulate(args: argparse.Namespace) -> int:
    from wmr_drive.cli import app

    cfg = _load_config(args)
    if cfg.sim is None:
        raise ConfigError(f"{args.config}: sim: simulate needs a `sim` section")
    trajectory = _parse_trajectory_arg(args.trajectory)
    if not args.duration > 0:
        raise ConfigError("--duration: expected seconds > 0")
    summary = app.simulate(cfg, trajectory, args.duration, log_path=args.log, can_log=args.can_log,
                           state_file=args.state_file)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        for key, value in summary.items():
            print(f"{key:>28}: {value}")
    return EXIT_ARMING if summary.get("startup_failure") else 0


def cmd_sim(args: argparse.Namespace) -> int:
    from wmr_drive.cli import app

    cfg = _load_config(args)
    if cfg.sim is None:
        raise ConfigError(f"{args.config}: sim: `wmr-drive sim` needs a `sim` section")
    from wmr_drive.runtime.process import ProcessGuard

    with ProcessGuard(crashes=False, process_ends=True) as guard:  # the stop signals end it cleanly
        return app.run_sim_server(cfg, guard.stop)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    command = next((a for a in argv if not a.startswith("-")), None)  # the options before it take no value
    parser = build_parser(command if command in _BUILTIN_COMMANDS or command in _PLUGIN_COMMANDS else None)
    args = parser.parse_args(argv)
    from wmr_drive.runtime.console import ConsoleHandler

    logging.basicConfig(  # a console that blocks or is gone never holds up or ends the daemon
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        handlers=[ConsoleHandler()],
    )
    handlers = {"run": cmd_run, "simulate": cmd_simulate, "sim": cmd_sim, "check-config": cmd_check_config}
    try:
        if getattr(args, "plugin", None) is not None:
            return int(args.plugin.run(args))
        return handlers[args.command](args)
    except ConfigError as exc:
        print(f"config error: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())


