"""`wmr-drive calibrate`: odometry calibration (C_r, C_l, l_a) without fixes (umbmark) or with them
(fixes), in lock-step simulation or with `--live` on the robot in real time (docs/calibration.md).

`command` is the CLI (add_arguments, run). UMBmark: `umbmark_formulas` (pure: the straight-run
pre-step and Borenstein's corrections), `umbmark` (the sequence of runs and its report), `runs`
(one run in lock-step and the measurers of its true end), `live` (the runs on the robot in real
time: `RealtimeDaemon`, also used by commission). Fixes: `fixes` (the guided session on the
daemon's estimator), `guided` (the command around it), `fixes_live` (the guided run in real time,
fixes over Zenoh). bench's calibration benchmark and commission reuse these runners; calibrate
imports neither of them.
"""
