"""`wmr-drive bench`: the daemon's loop timing, CPU, telemetry latency, simulation speed and start-up
(docs/performance.md), and with `--calibration` the issue-14 calibration benchmark.

`command` is the CLI (add_arguments, run); `procs` starts and stops the children and reads their
CPU time; `probes` is the children themselves (`python -m wmr_drive.tools.bench.probes MODE`),
`phases` the cycle split they measure with; `report` the machine header, the targets, medians and
table. The calibration benchmark: `calibration` (scenario x seed in lock-step, on calibrate's
runners), `calibration_scenarios` (the scenarios and their acceptance figures),
`calibration_metrics` (the per-cycle record and its figures, on ground truth), `estimator_cost`
(the estimator alone, timed) and `calibration_report` (the Markdown report).
"""
