"""`wmr-drive bench [--seconds N] [--json]`: measure the daemon's loop timing, CPU, telemetry,
simulation speed and start-up, in one process tree, and print a table (or JSON).

Three real-time runs, each a fresh `wmr-drive sim` (socketcand hub) and a fresh daemon (two ODrive
axes, Kanayama tracking the paper's diagonal, telemetry at 50 Hz on a Zenoh peer on a free
loopback port, a fake $NOTIFY_SOCKET to time start -> READY), measured for N seconds after a
1 s warm-up beside a bare sleep-to-deadline loop in its own process (the machine's floor):

- ``live``: one pose subscriber in another process: loop timing, CPU, pose age on arrival;
- ``none``: no telemetry subscriber: the loop's lateness with nobody listening;
- ``frozen``: a subscriber to everything, SIGSTOPped: the loop's lateness with a stuck reader.

Then the transport's own latency (a bare publisher process to the same subscriber probe) and
`wmr-drive simulate` of the diagonal (1000 s of robot time: the 141.4 s line, then holding its
end) as a factor of real time, of the loop and of the whole process.

`wmr-drive bench --calibration [--seeds N] [--scenario NAME ...] [--json]` runs the issue-14
calibration acceptance benchmark instead (wmr_drive/tools/bench/calibration.py): every scenario
over N seeds in lock-step, judged on ground truth; exit 1 if a check fails.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path
from typing import Any

from wmr_drive.tools import compiled_build
from wmr_drive.tools.bench import procs, report
from wmr_drive.tools.bench.procs import (
    REPO,
    RESULT_TAG,
    Child,
    NotifyListener,
    free_port,
    process_cpu_s,
    process_user_system_s,
    system_cpu_s,
    thread_cpu_s,
)

HUB_CONFIG = REPO / "config" / "sim-hub.yaml"
SIM_CONFIG = REPO / "config" / "sim.yaml"
COMPILED_TREE = REPO / "build" / "compiled"  # where `make fast` puts the compiled copy
DIAGONAL = {"kind": "line", "start": [0.0, 0.0], "end": [10.0, 10.0], "speed": 0.1}
LOOP_RATE_HZ = 100.0
TELEMETRY_RATE_HZ = 50.0
WARMUP_S = 1.0  # after READY, before the phase: routes set up, caches warm
READY_TIMEOUT_S = 30.0
RUN_KINDS = ("live", "none", "frozen")
PHASES_RUN = "none"  # the real-time run that splits its cycles into phases
SIMULATE_S = 1000.0  # robot time of the simulate run: the diagonal (141.4 s), then holding its end
PHASE_KEYS = tuple(
    [f"{name}_{q}_us" for name in ("read", "update", "write", "publish", "python_can", "python_can_recv",
                                   "python_can_send") for q in ("p50", "p99")]
    + ["python_can_share_pct", "without_python_can_p50_us", "phase_cycles"]
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=float, default=10.0,
                        help="length of each measured phase [s] (default 10; three real-time runs)")
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--repeat", type=int, default=1, help="run the whole bench this many times; report medians")
    parser.add_argument("--compiled", nargs="?", const=str(COMPILED_TREE), default=None, metavar="DIR",
                        help="run the daemon, the simulator and simulate on the mypyc-compiled copy that "
                             "`make fast` builds (default DIR: build/compiled); simulate is also timed "
                             "on the pure sources in the same run")
    parser.add_argument("--calibration", action="store_true",
                        help="instead: the calibration acceptance benchmark (issue 14), lock-step, per scenario x seed")
    parser.add_argument("--seeds", type=int, default=20, help="with --calibration: seeds per scenario (default 20)")
    parser.add_argument("--scenario", action="append", default=None, metavar="NAME",
                        help="with --calibration: only this scenario (repeatable)")


def run(args: argparse.Namespace) -> int:
    if args.calibration:
        return _run_calibration(args)
    seconds = float(args.seconds)
    if not (math.isfinite(seconds) and seconds > 0):
        print("bench: --seconds must be > 0", file=sys.stderr)
        return 2
    if args.repeat < 1:
        print("bench: --repeat must be >= 1", file=sys.stderr)
        return 2
    compiled = None
    if args.compiled is not None:
        compiled = Path(args.compiled).resolve()
        stale = compiled_build.stale_source(compiled)
        if stale is not None:
            print(f"bench: the compiled build in {compiled} is missing or older than {stale}: "
                  "run 'make fast' first", file=sys.stderr)
            return 2
    repeats = [measure(seconds, progress=None if args.json else _progress, compiled=compiled)
               for _ in range(args.repeat)]
    results = repeats[0] if len(repeats) == 1 else report.median_results(repeats)
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        print(report.render_table(results))
    return 0


def _run_calibration(args: argparse.Namespace) -> int:
    from wmr_drive.tools.bench import calibration, calibration_report
    from wmr_drive.tools.calibrate.command import quiet_drivers

    quiet_drivers(args)
    if args.seeds < 1:
        print("bench: --seeds must be >= 1", file=sys.stderr)
        return 2
    try:
        result = calibration.run_benchmark(range(1, args.seeds + 1), args.scenario,
                                                 progress=None if args.json else _progress)
    except KeyError as exc:
        print(f"bench: {exc.args[0]}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result, indent=2, default=str))
    else:
        print(calibration_report.render(result))
    passed = all(c["passed"] for sc in result["scenarios"].values() for c in sc["checks"])
    return 0 if passed else 1


def _progress(text: str) -> None:
    print(f"bench: {text}", file=sys.stderr, flush=True)


def measure(seconds: float, progress: Any = None, compiled: Path | None = None) -> dict[str, Any]:
    """Every section's numbers (see the module docstring); times carry their unit in the key.
    `compiled`: the tree of `make fast` that every child runs on (None: the pure sources)."""
    say = progress or (lambda text: None)
    results: dict[str, Any] = {"machine": report.machine_info(), "seconds": seconds,
                               "build": "compiled" if compiled else "pure"}
    say(f"simulate: the diagonal, {SIMULATE_S:g} s of robot time")
    if compiled is not None:
        pure = simulate_speed()  # the pure sources, in the same run: the compiled copy's ratio
    procs.use_compiled(compiled)
    try:
        results["simulate"] = simulate_speed()
        if compiled is not None:
            results["simulate"]["pure_process_real_time_factor"] = pure["process_real_time_factor"]
            results["simulate"]["speed_up_over_pure"] = pure["process_wall_time_s"] / results["simulate"][
                "process_wall_time_s"]
        runs: dict[str, dict[str, Any]] = {}
        for kind in RUN_KINDS:
            say(f"real-time run '{kind}': {seconds:g} s measured")
            # The cycle split wraps methods on the instances, which compiled classes do not allow:
            # a compiled daemon gives python-can's share only.
            split = ("" if kind != PHASES_RUN else "--phases" if compiled is None else "--can-share")
            runs[kind] = realtime_run(kind, seconds, split)
    finally:
        procs.use_compiled(None)
    say("telemetry transport alone: bare publisher -> subscriber")
    transport = transport_latency(min(seconds, 5.0))
    results.update(sections(runs, transport))
    results["runs"] = runs
    results["targets"] = report.evaluate_targets(results)
    return results


def sections(runs: dict[str, dict[str, Any]], transport: dict[str, float]) -> dict[str, Any]:
    """The report's sections from the raw runs."""
    live, none, frozen = runs["live"], runs["none"], runs["frozen"]
    loop, base = live["loop"], live["baseline"]
    loop_section = {
        "rate_hz": LOOP_RATE_HZ,
        "cycles": loop["cycles"],
        "period_p50_ms": loop["period_p50_ms"],
        "lateness_p50_us": loop["lateness_p50_us"],
        "lateness_p99_us": loop["lateness_p99_us"],
        "lateness_max_us": loop["lateness_max_us"],
        "overruns": loop["overruns"],
        "cycle_p50_us": loop["cycle_p50_us"],
        "cycle_p99_us": loop["cycle_p99_us"],
        "cycle_max_us": loop["cycle_max_us"],
        # The telemetry's puts, made by the control thread after its cycle (not in cycle compute).
        "telemetry_on_loop_p50_us": loop.get("telemetry_on_loop_p50_us", math.nan),
        "telemetry_on_loop_p99_us": loop.get("telemetry_on_loop_p99_us", math.nan),
        "telemetry_on_loop_max_us": loop.get("telemetry_on_loop_max_us", math.nan),
        "baseline_period_p50_ms": base["period_p50_ms"],
        "baseline_lateness_p50_us": base["lateness_p50_us"],
        "baseline_lateness_p99_us": base["lateness_p99_us"],
        "baseline_lateness_max_us": base["lateness_max_us"],
        "baseline_overruns": base["overruns"],
        "lateness_p99_minus_baseline_us": loop["lateness_p99_us"] - base["lateness_p99_us"],
        "lateness_p99_ratio_to_baseline": _ratio(loop["lateness_p99_us"], base["lateness_p99_us"]),
        "status_lateness_p99_us": live["status_loop"].get("lateness_p99_us", math.nan),
        "status_cycle_p99_us": live["status_loop"].get("cycle_p99_us", math.nan),
        # The cycle split (phases), measured in the run without a subscriber: read / update /
        # write / publish and python-can's own time, and that run's own cycle compute beside them.
        **{key: runs[PHASES_RUN]["loop"].get(key, math.nan) for key in PHASE_KEYS},
        "phases_run_cycle_p50_us": runs[PHASES_RUN]["loop"]["cycle_p50_us"],
    }
    cpu_section = {
        "daemon_pct_of_one_core": live["cpu"]["daemon_pct"],
        "daemon_system_pct_of_one_core": live["cpu"]["daemon_system_pct"],
        "daemon_no_subscriber_pct_of_one_core": none["cpu"]["daemon_pct"],
        "baseline_loop_pct_of_one_core": live["baseline"]["cpu_pct"],
        # Against the bare loop of the same run: what the daemon costs beyond waking at its rate.
        "daemon_minus_baseline_pp": live["cpu"]["daemon_pct"] - live["baseline"]["cpu_pct"],
        "daemon_no_subscriber_minus_baseline_pp": none["cpu"]["daemon_pct"] - none["baseline"]["cpu_pct"],
        "daemon_to_baseline_ratio": _ratio(live["cpu"]["daemon_pct"], live["baseline"]["cpu_pct"]),
        "sim_pct_of_one_core": live["cpu"]["sim_pct"],
        "machine_busy_pct_of_all_cores": live["cpu"]["machine_busy_pct"],
        "daemon_threads_pct": live["cpu"]["threads_pct"],
    }
    telemetry_section = {
        "pose_age_p50_us": live["subscriber"]["age_p50_us"],
        "pose_age_p99_us": live["subscriber"]["age_p99_us"],
        "pose_age_min_us": live["subscriber"]["age_min_us"],
        "pose_samples": live["subscriber"]["samples"],
        "pose_period_p50_ms": live["subscriber"]["period_p50_ms"],
        "transport_age_p50_us": transport["age_p50_us"],
        "transport_age_p99_us": transport["age_p99_us"],
        "lateness_p99_no_subscriber_us": none["loop"]["lateness_p99_us"],
        "lateness_p99_frozen_subscriber_us": frozen["loop"]["lateness_p99_us"],
        "lateness_max_frozen_subscriber_us": frozen["loop"]["lateness_max_us"],
        "telemetry_on_loop_max_frozen_subscriber_us": frozen["loop"].get("telemetry_on_loop_max_us", math.nan),
        "frozen_minus_none_lateness_p99_us": frozen["loop"]["lateness_p99_us"] - none["loop"]["lateness_p99_us"],
        "baseline_lateness_p99_no_subscriber_us": none["baseline"]["lateness_p99_us"],
        "baseline_lateness_p99_frozen_subscriber_us": frozen["baseline"]["lateness_p99_us"],
        "frozen_telemetry_dropped": frozen["telemetry_dropped"],
    }
    startup = [runs[k]["start_to_ready_s"] for k in RUN_KINDS]
    startup_section = {
        "start_to_ready_s": statistics.median(startup),
        "start_to_ready_max_s": max(startup),
        "samples": float(len(startup)),
    }
    return {"loop": loop_section, "cpu": cpu_section, "telemetry": telemetry_section, "startup": startup_section}


def _ratio(a: float, b: float) -> float:
    return a / b if b > 0 else math.inf


# --- simulate ----------------------------------------------------------------------------------


def simulate_speed(duration_s: float = SIMULATE_S) -> dict[str, float]:
    """`wmr-drive simulate` of the diagonal in a fresh process: wall time and real-time factor,
    of the loop alone and of the whole process (interpreter start, imports, build, loop, exit)."""
    argv, env = procs.child_command(["-m", "wmr_drive.cli", "simulate", "--config", str(SIM_CONFIG),
                                           "--trajectory", json.dumps(DIAGONAL), "--duration",
                                           f"{duration_s:.2f}", "--json"])
    t0_s = time.monotonic()
    done = subprocess.run(argv, capture_output=True, text=True, cwd=REPO, env=env, timeout=600)
    process_s = time.monotonic() - t0_s
    if done.returncode != 0:
        raise RuntimeError(f"simulate failed ({done.returncode}):\n{done.stdout}\n{done.stderr}")
    summary = json.loads(done.stdout)
    return {
        "robot_time_s": float(summary["robot_time_s"]),
        "wall_time_s": float(summary["wall_time_s"]),
        "real_time_factor": float(summary["robot_time_s"]) / float(summary["wall_time_s"]),
        "process_wall_time_s": process_s,  # with interpreter start and imports
        "process_real_time_factor": float(summary["robot_time_s"]) / process_s,
        "cycles": float(summary["cycles"]),
    }


# --- real-time runs ----------------------------------------------------------------------------


class StatusWatch:
    """A Zenoh client in this process keeping the daemon's latest `<prefix>/status` payload."""

    def __init__(self, endpoint: str, key: str) -> None:
        from wmr_drive.telemetry.session import client_mapping, open_session

        self._session = open_session(client_mapping(endpoint), None)
        self._lock = threading.Lock()
        self._latest: dict[str, Any] = {}
        self._sub = self._session.declare_subscriber(key, self._on_sample)

    def _on_sample(self, sample: Any) -> None:
        status = json.loads(sample.payload.to_bytes())
        with self._lock:
            self._latest = status

    def latest(self) -> dict[str, Any]:
        with self._lock:
            return dict(self._latest)

    def close(self) -> None:
        from wmr_drive.telemetry.session import close_session

        with contextlib.suppress(Exception):
            self._sub.undeclare()  # type: ignore[no-untyped-call]
        close_session(self._session)


def _result(child: Child, timeout_s: float) -> dict[str, Any]:
    line = child.wait_line(RESULT_TAG, timeout_s)
    return dict(json.loads(line[line.index(RESULT_TAG) + len(RESULT_TAG):]))


def _zenoh_override(port: int) -> str:
    mapping = {"mode": "peer", "listen/endpoints": [f"tcp/127.0.0.1:{port}"], "connect/endpoints": [],
               "scouting/multicast/enabled": False}
    return "telemetry.zenoh=" + json.dumps(mapping)  # JSON is YAML flow syntax


@contextlib.contextmanager
def _temp_path(suffix: str) -> Iterator[str]:
    fd, path = tempfile.mkstemp(prefix="wmr-bench-", suffix=suffix)
    os.close(fd)
    try:
        yield path
    finally:
        with contextlib.suppress(OSError):
            os.unlink(path)


def realtime_run(kind: str, seconds: float, split: str = "") -> dict[str, Any]:
    """One sim + daemon pair; `kind` is live, none or frozen (the telemetry subscriber);
    `split`: "--phases" (the daemon's cycles cut into read / update / write / publish and
    python-can), "--can-share" (python-can only) or "" (none)."""
    with ExitStack() as stack:
        hub_port, zenoh_port = free_port(), free_port()
        endpoint = f"tcp/127.0.0.1:{zenoh_port}"
        sim = Child(["-m", "wmr_drive.cli", "sim", "--config", str(HUB_CONFIG), "--set", f"sim.hub.port={hub_port}"])
        stack.callback(sim.stop)
        sim.wait_line("socketcand hub on", READY_TIMEOUT_S)

        notify = NotifyListener()
        stack.callback(notify.close)
        stats_path = stack.enter_context(_temp_path(".json"))
        # The cycle split's wrappers cost each cycle a few µs: only the run without a subscriber
        # carries them, so the live run's cycle compute is the daemon's own.
        daemon = Child(
            ["-m", "wmr_drive.tools.bench.probes", "daemon", "--stats-out", stats_path,
             *([split] if split else []), "--",
             "run", "--config", str(HUB_CONFIG), "--set", f"bus.port={hub_port}",
             "--set", _zenoh_override(zenoh_port), "--set", f"telemetry.rate_hz={TELEMETRY_RATE_HZ:g}",
             "--set", f"control.rate_hz={LOOP_RATE_HZ:g}", "--trajectory", json.dumps(DIAGONAL)],
            env={"NOTIFY_SOCKET": notify.address},
        )
        stack.callback(daemon.stop)
        ready_s = notify.wait_ready(READY_TIMEOUT_S)
        if ready_s is None:
            raise RuntimeError(f"daemon not READY within {READY_TIMEOUT_S} s:\n{daemon.output()[-3000:]}")
        start_to_ready_s = ready_s - daemon.started_s

        watch = StatusWatch(endpoint, "wmr/sim1/status")
        stack.callback(watch.close)
        subscriber = None
        if kind in ("live", "frozen"):
            key = "wmr/sim1/pose" if kind == "live" else "wmr/sim1/**"
            extra = ["--small-rcvbuf"] if kind == "frozen" else []
            subscriber = Child(["-m", "wmr_drive.tools.bench.probes", "subscribe", "--endpoint", endpoint, "--key", key,
                                *extra])
            stack.callback(subscriber.stop, 5.0, signal.SIGKILL if kind == "frozen" else signal.SIGTERM)
            subscriber.wait_line("READY", READY_TIMEOUT_S)
            if kind == "frozen":
                subscriber.send_signal(signal.SIGSTOP)

        start_unix_s = time.time() + WARMUP_S
        baseline = Child(["-m", "wmr_drive.tools.bench.probes", "baseline", "--rate-hz", f"{LOOP_RATE_HZ:g}",
                          "--seconds", f"{seconds:g}", "--start-unix-s", f"{start_unix_s:.6f}"])
        stack.callback(baseline.stop)
        baseline.wait_line("READY", READY_TIMEOUT_S)
        time.sleep(max(0.0, start_unix_s - time.time()))

        # The phase: the daemon marks its statistics, the baseline loop starts, CPU counters are read.
        daemon.send_signal(signal.SIGUSR2)
        t0_s = time.monotonic()
        cpu0, sim0, threads0, machine0 = (process_user_system_s(daemon.pid), process_cpu_s(sim.pid),
                                          thread_cpu_s(daemon.pid), system_cpu_s())
        dropped0 = watch.latest().get("counters", {}).get("telemetry_dropped", 0)
        time.sleep(seconds)
        t1_s = time.monotonic()
        cpu1, sim1, threads1, machine1 = (process_user_system_s(daemon.pid), process_cpu_s(sim.pid),
                                          thread_cpu_s(daemon.pid), system_cpu_s())
        status = watch.latest()
        elapsed_s = t1_s - t0_s

        base_result = _result(baseline, seconds + 30.0)
        sub_result: dict[str, Any] = {}
        if subscriber is not None and kind == "live":
            subscriber.send_signal(signal.SIGTERM)
            sub_result = _result(subscriber, 10.0)
        watch.close()
        rc = daemon.stop()
        if rc != 0:
            raise RuntimeError(f"daemon exited {rc}:\n{daemon.output()[-3000:]}")
        with open(stats_path, encoding="utf-8") as fh:
            loop = json.load(fh)
        if not loop:
            raise RuntimeError("the daemon wrote no loop statistics (RealtimeRunner not swapped?)")

        busy = machine1[0] - machine0[0]
        total = machine1[1] - machine0[1]
        threads_pct = {name: 100.0 * (t - threads0.get(name, 0.0)) / elapsed_s for name, t in threads1.items()}
        return {
            "kind": kind,
            "start_to_ready_s": start_to_ready_s,
            "loop": loop,
            "baseline": base_result,
            "subscriber": sub_result,
            "status_loop": dict(status.get("loop", {})),
            "telemetry_dropped": float(status.get("counters", {}).get("telemetry_dropped", 0) - dropped0),
            "cpu": {
                "daemon_pct": 100.0 * (sum(cpu1) - sum(cpu0)) / elapsed_s,
                "daemon_system_pct": 100.0 * (cpu1[1] - cpu0[1]) / elapsed_s,  # kernel side (syscalls)
                "sim_pct": 100.0 * (sim1 - sim0) / elapsed_s,
                "machine_busy_pct": 100.0 * busy / total if total > 0 else math.nan,
                "threads_pct": dict(sorted(threads_pct.items(), key=lambda kv: -kv[1])),
                "elapsed_s": elapsed_s,
            },
        }
    raise AssertionError("unreachable")  # ExitStack does not swallow exceptions


def transport_latency(seconds: float) -> dict[str, float]:
    """A bare Zenoh publisher process at the telemetry rate -> the subscriber probe: one-way latency."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    with ExitStack() as stack:
        publisher = Child(["-m", "wmr_drive.tools.bench.probes", "publish", "--listen", endpoint, "--key", "bench/pose",
                           "--rate-hz", f"{TELEMETRY_RATE_HZ:g}"])
        stack.callback(publisher.stop)
        publisher.wait_line("READY", READY_TIMEOUT_S)
        subscriber = Child(["-m", "wmr_drive.tools.bench.probes", "subscribe", "--endpoint", endpoint,
                            "--key", "bench/pose"])
        stack.callback(subscriber.stop)
        subscriber.wait_line("READY", READY_TIMEOUT_S)
        time.sleep(seconds)
        subscriber.send_signal(signal.SIGTERM)
        return {k: float(v) for k, v in _result(subscriber, 10.0).items()}
    raise AssertionError("unreachable")
