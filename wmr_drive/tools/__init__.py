"""Tools behind the CLI's sub-commands and the Makefile (imported by the CLI only).

A map of the package. One subpackage per command of more than two modules, each with a `command`
module that is the CLI (add_arguments, run; wmr_drive.cli.main names it):

- `bench/`: `wmr-drive bench`, loop timing, CPU, telemetry latency, simulation speed, and the
  calibration benchmark (`--calibration`: its scenarios, metrics and estimator cost).
- `calibrate/`: `wmr-drive calibrate`, odometry calibration by UMBmark or a guided run with fixes,
  in lock-step or live.
- `paper/`: `wmr-drive paper`, the paper's experiments and report, with the published values
  (`paper/published.yaml`, package data).
- `commission/`, `identify/`, `scan/`: `wmr-drive commission`, `identify`, `scan`.
- `docs_ref/`: the documentation's generated reference pages (run by the docs build).

Shared by several commands, flat here:

- `lockstep`: the daemon stack against the simulated robot, cycle by cycle (calibrate, bench, commission).
- `run_metrics`: the metrics of one run log and its CSV loader (paper, plot, identify, mcap_log).
- `mcap_log`: a run read from an MCAP file as a run_metrics.RunLog (plot, identify).
- `plot`: `wmr-drive plot`, and the figures of the paper report (paper).
- `compiled_build`: `make fast`, the mypyc-compiled copy (and bench's `--compiled` runs).
- `lockfile`: `make lock` / `make install`, requirements.lock written and checked.

Imports go one way: a command subpackage imports the shared modules, calibrate (whose runners
bench and commission reuse) and identify (whose fit and twin commission uses), never another
command; calibrate and identify import no command, the shared modules no command subpackage
(import-linter contract `tools-commands`, pyproject.toml).
"""
