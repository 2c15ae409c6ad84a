"""The child programs of `wmr-drive bench`, run as `python -m wmr_drive.tools.bench.probes MODE ...`.

- ``baseline --rate-hz R --seconds S [--start-unix-s T]``: a bare sleep-to-deadline loop with the real-time runner's
  deadline logic and nothing else, run beside the daemon as the machine's own timing floor.
- ``subscribe --endpoint E --key K [--small-rcvbuf]``: a Zenoh client recording each pose's age
  on arrival (receive UNIX time minus the pose's `t`); prints READY on the first sample and its
  result on SIGTERM. The frozen-subscriber run SIGSTOPs it.
- ``publish --listen E --key K --rate-hz R``: a bare Zenoh peer putting pose-shaped payloads
  stamped just before each put: with ``subscribe`` it gives the transport's own latency.
- ``daemon --stats-out FILE -- <wmr-drive args>``: `wmr-drive run` itself, with the control
  core's `LoopStats` swapped for `PhasedLoopStats` (same `record`, so the same hot path) and a
  (with ``--phases``) a `phases.PhaseTimer` splitting each cycle into read / update /
  write / publish and python-can's own time: SIGUSR2 marks the start of the measured phase and
  at exit the phase's loop statistics go to FILE.

Results are one line `BENCH-RESULT {json}` on stdout; times in the JSON carry their unit.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import signal
import sys
import threading
import time
from array import array
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from wmr_drive.runtime.loop_stats import LoopStats
from wmr_drive.runtime.process import ProcessGuard
from wmr_drive.tools.bench.phases import PhaseTimer
from wmr_drive.tools.bench.procs import RESULT_TAG

SMALL_RCVBUF_BYTES = 4096  # the frozen subscriber's socket buffer: its backlog fills within seconds


def percentiles_us(values_s: np.ndarray, prefix: str) -> dict[str, float]:
    """p50, p99 and max of `values_s` [s] as `<prefix>_p50_us`, ... [µs]; zeros when empty."""
    if values_s.size == 0:
        return {f"{prefix}_p50_us": 0.0, f"{prefix}_p99_us": 0.0, f"{prefix}_max_us": 0.0}
    return {
        f"{prefix}_p50_us": float(np.percentile(values_s, 50) * 1e6),
        f"{prefix}_p99_us": float(np.percentile(values_s, 99) * 1e6),
        f"{prefix}_max_us": float(values_s.max() * 1e6),
    }


def emit(result: dict[str, Any]) -> None:
    print(RESULT_TAG + json.dumps(result), flush=True)


# --- baseline ----------------------------------------------------------------------------------


def bare_loop(rate_hz: float, seconds: float) -> dict[str, float]:
    """RealtimeRunner._loop with an empty cycle: lateness, period and overruns of sleep-to-deadline."""
    period_s = 1.0 / rate_hz
    n = max(1, math.floor(seconds * rate_hz))
    lateness_s = array("d", bytes(8 * n))
    periods_s = array("d", bytes(8 * n))
    overruns = 0
    clock, sleep = time.monotonic, time.sleep
    deadline = clock()
    last_start = deadline - period_s
    for i in range(n):
        now = clock()
        if deadline > now:
            sleep(deadline - now)
            now = clock()
        lateness_s[i] = now - deadline
        periods_s[i] = now - last_start
        last_start = now
        deadline += period_s
        end = clock()
        if end >= deadline:
            overruns += 1
            deadline += (math.floor((end - deadline) / period_s) + 1) * period_s
    lat = np.frombuffer(lateness_s, dtype=np.float64)
    per = np.frombuffer(periods_s, dtype=np.float64)[1:]
    return {
        "cycles": float(n),
        "overruns": float(overruns),
        **percentiles_us(lat, "lateness"),
        "period_p50_ms": float(np.percentile(per, 50) * 1e3) if per.size else period_s * 1e3,
    }


def _baseline(argv: Sequence[str]) -> int:
    p = argparse.ArgumentParser(prog="bench.probes baseline")
    p.add_argument("--rate-hz", type=float, required=True)
    p.add_argument("--seconds", type=float, required=True)
    p.add_argument("--start-unix-s", type=float, default=0.0, help="begin at this UNIX time (the daemon's phase)")
    args = p.parse_args(argv)
    print("READY", flush=True)
    time.sleep(max(0.0, args.start_unix_s - time.time()))
    cpu0_s, t0_s = time.process_time(), time.monotonic()
    result = bare_loop(args.rate_hz, args.seconds)
    # What one Python thread waking at the loop rate costs on this machine: the daemon's CPU floor.
    result["cpu_pct"] = 100.0 * (time.process_time() - cpu0_s) / (time.monotonic() - t0_s)
    emit(result)
    return 0


# --- pose subscriber -----------------------------------------------------------------------------


class PoseAges:
    """Arrival records of pose samples: receive UNIX time, the pose's `t` and `seq`."""

    def __init__(self) -> None:
        self.received_s: list[float] = []
        self.stamp_s: list[float] = []
        self.seq: list[int] = []

    def add(self, received_s: float, payload: bytes) -> None:
        pose = json.loads(payload)
        self.received_s.append(received_s)
        self.stamp_s.append(float(pose["t"]))
        self.seq.append(int(pose["seq"]))

    def summary(self) -> dict[str, float]:
        """Age on arrival p50/p99/max [µs] and the loop period from `t` and `seq` deltas [ms]."""
        received = np.asarray(self.received_s)
        stamp = np.asarray(self.stamp_s)
        seq = np.asarray(self.seq, dtype=np.float64)
        out: dict[str, float] = {"samples": float(received.size), **percentiles_us(received - stamp, "age")}
        out["age_min_us"] = float((received - stamp).min() * 1e6) if received.size else 0.0
        dseq = np.diff(seq)
        ok = dseq > 0
        per = np.diff(stamp)[ok] / dseq[ok]
        out["period_p50_ms"] = float(np.percentile(per, 50) * 1e3) if per.size else 0.0
        out["seq_step_p50"] = float(np.percentile(dseq[ok], 50)) if ok.any() else 0.0
        return out


def stop_on_signals() -> threading.Event:
    """An event the stop signals (TERM, INT, HUP, QUIT) set, for the rest of this child process."""
    return ProcessGuard(crashes=False).__enter__().stop  # never left: the process ends with it


def _subscribe(argv: Sequence[str]) -> int:
    import zenoh

    from wmr_drive.telemetry.session import client_mapping, close_session, open_session

    p = argparse.ArgumentParser(prog="bench.probes subscribe")
    p.add_argument("--endpoint", required=True)
    p.add_argument("--key", required=True)
    p.add_argument("--small-rcvbuf", action="store_true", help="a tiny TCP receive buffer (frozen run)")
    args = p.parse_args(argv)
    stop = stop_on_signals()
    mapping: dict[str, Any] = client_mapping(args.endpoint)
    if args.small_rcvbuf:
        mapping["transport/link/tcp/so_rcvbuf"] = SMALL_RCVBUF_BYTES
    session = open_session(mapping, None)
    ages = PoseAges()
    first = threading.Event()

    def on_sample(sample: zenoh.Sample) -> None:
        now_s = time.time()  # first: decoding is not the transport's latency
        if str(sample.key_expr).endswith("/pose"):
            ages.add(now_s, sample.payload.to_bytes())
            first.set()

    sub = session.declare_subscriber(args.key, on_sample)
    try:
        while not first.wait(0.05):
            if stop.is_set():
                break
        print("READY", flush=True)
        stop.wait()
    finally:
        sub.undeclare()  # type: ignore[no-untyped-call]
        close_session(session)
    emit(ages.summary())
    return 0


# --- the daemon with phase statistics ------------------------------------------------------------


class PhasedLoopStats(LoopStats):
    """LoopStats (same ring buffers, same `record`) plus a mark: statistics of the cycles since it."""

    def __init__(self, rate_hz: float, window: int = 2048) -> None:
        super().__init__(rate_hz, window)
        self._mark_cycles = 0
        self._mark_overruns = 0
        # Each call of a sample consumer the control thread makes itself (the telemetry's puts,
        # after the cycle: not in its compute time) [s], since the mark.
        self.consumer_s: list[float] = []

    def mark(self) -> None:
        """The measured phase starts now."""
        self._mark_cycles = self.cycles
        self._mark_overruns = self.overruns
        self.consumer_s = []

    def timed_consumer(self, consumer: Any) -> Any:
        """`consumer`, its calls timed into `consumer_s`."""
        clock = time.perf_counter

        def timed(sample: Any) -> None:
            t0 = clock()
            try:
                consumer(sample)
            finally:
                self.consumer_s.append(clock() - t0)

        return timed

    def phase_summary(self) -> dict[str, float]:
        """Lateness, compute time [µs], period [ms] and overruns of the cycles since `mark`
        (the last `window` of them at most)."""
        n = min(self.cycles - self._mark_cycles, self._window)
        index = self._index  # the next write: everything before it (cyclically) is in time order

        def last(buf: array[float]) -> np.ndarray:
            data = np.roll(np.frombuffer(buf, dtype=np.float64).copy(), -index)
            return data[data.size - n:] if n > 0 else data[:0]

        per = last(self._period_s)
        return {
            "cycles": float(n),
            "overruns": float(self.overruns - self._mark_overruns),
            **percentiles_us(last(self._lateness_s), "lateness"),
            **percentiles_us(last(self._compute_s), "cycle"),
            "period_p50_ms": float(np.percentile(per, 50) * 1e3) if per.size else 0.0,
            "window_cycles": float(self._window),
            **percentiles_us(np.array(self.consumer_s), "telemetry_on_loop"),
            "telemetry_on_loop_calls": float(len(self.consumer_s)),
        }


class CanShareLoopStats(PhasedLoopStats):
    """PhasedLoopStats that also hands each cycle's compute time to `cycle_hook` (the bus-only
    PhaseTimer of a compiled daemon: the end of each cycle)."""

    def __init__(self, rate_hz: float, cycle_hook: Callable[[float], None]) -> None:
        super().__init__(rate_hz)
        self.cycle_hook = cycle_hook

    def record(self, lateness_s: float, compute_s: float, period_s: float) -> None:
        super().record(lateness_s, compute_s, period_s)
        self.cycle_hook(compute_s)


def name_os_threads() -> None:
    """Give every Python thread started from now on its name at the OS level too (15 bytes, comm),
    so that /proc/<pid>/task/*/stat tells the control thread from the telemetry threads."""
    import ctypes
    import ctypes.util

    try:
        prctl = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True).prctl
    except (OSError, AttributeError):
        return
    pr_set_name = 15
    bootstrap = threading.Thread._bootstrap_inner  # type: ignore[attr-defined]

    def named_bootstrap(thread: threading.Thread) -> None:
        prctl(pr_set_name, thread.name.encode("utf-8", "replace")[:15], 0, 0, 0)
        bootstrap(thread)

    threading.Thread._bootstrap_inner = named_bootstrap  # type: ignore[attr-defined]


def _daemon(argv: Sequence[str]) -> int:
    from wmr_drive.cli import app
    from wmr_drive.cli import main as cli
    from wmr_drive.runtime.runners import RealtimeRunner

    name_os_threads()

    p = argparse.ArgumentParser(prog="bench.probes daemon")
    p.add_argument("--stats-out", required=True)
    p.add_argument("--phases", action="store_true",
                   help="split each cycle into read/update/write/publish (costs the cycle a few µs)")
    p.add_argument("--can-share", action="store_true",
                   help="only python-can's time per cycle (for a compiled daemon, whose methods cannot be wrapped)")
    p.add_argument("cli_args", nargs=argparse.REMAINDER)
    args = p.parse_args(argv)
    cli_args = args.cli_args[1:] if args.cli_args[:1] == ["--"] else args.cli_args
    stats: list[PhasedLoopStats] = []
    phases = PhaseTimer()

    # A factory in RealtimeRunner's place, not a subclass: compiled classes (`make fast`) cannot
    # have interpreted subclasses.
    def phased_runner(core: Any, **kwargs: Any) -> RealtimeRunner:
        # Swapped before the thread starts: the loop binds core.stats once, at its start.
        core.stats = (CanShareLoopStats(core.stats.rate_hz, phases.end_cycle) if args.can_share and not args.phases
                      else PhasedLoopStats(core.stats.rate_hz))
        stats.append(core.stats)
        sample_call, loop_stats = core.sample_call, core.stats
        # A compiled ControlCore has no instance attributes to put a wrapper in: its telemetry on
        # the control thread then goes untimed (0 calls reported).
        with contextlib.suppress(AttributeError, TypeError):
            core.sample_call = lambda period_s, consumer: sample_call(
                period_s, loop_stats.timed_consumer(consumer))
        if args.phases:
            phases.install(core)
        elif args.can_share:
            phases.install_bus_only(core)
        return RealtimeRunner(core, **kwargs)

    def mark(*_: Any) -> None:
        if stats:
            stats[-1].mark()
            phases.mark()

    app.RealtimeRunner = phased_runner  # type: ignore[attr-defined,assignment]  # run_daemon looks it up per call
    signal.signal(signal.SIGUSR2, mark)
    try:
        rc = cli.main(cli_args)
    finally:
        split = phases.phase_summary() if args.phases or args.can_share else {}
        result = {**stats[-1].phase_summary(), **split} if stats else {}
        with open(args.stats_out, "w", encoding="utf-8") as fh:
            json.dump(result, fh)
    return rc


# --- a bare publisher: the transport's own latency -----------------------------------------------


def _publish(argv: Sequence[str]) -> int:
    """Pose-shaped payloads stamped just before each put, as the daemon's publisher sends them."""
    import msgspec
    import zenoh

    from wmr_drive.telemetry.schema import Pose
    from wmr_drive.telemetry.session import close_session, open_session

    p = argparse.ArgumentParser(prog="bench.probes publish")
    p.add_argument("--listen", required=True, help="endpoint this peer listens on")
    p.add_argument("--key", required=True)
    p.add_argument("--rate-hz", type=float, required=True)
    args = p.parse_args(argv)
    stop = stop_on_signals()
    session = open_session({"mode": "peer", "listen/endpoints": [args.listen], "connect/endpoints": [],
                            "scouting/multicast/enabled": False}, None)
    publisher = session.declare_publisher(args.key, encoding=zenoh.Encoding.APPLICATION_JSON,
                                          congestion_control=zenoh.CongestionControl.DROP, express=True)
    encode = msgspec.json.Encoder().encode
    period_s = 1.0 / args.rate_hz
    print("READY", flush=True)
    seq = 0
    deadline_s = time.monotonic()
    try:
        while not stop.is_set():
            seq += 1
            publisher.put(encode(Pose(t=time.time(), seq=seq, x_m=1.0, y_m=2.0, theta_rad=0.5,
                                      v_m_s=0.1, omega_rad_s=0.0)))
            deadline_s += period_s
            stop.wait(max(0.0, deadline_s - time.monotonic()))
    finally:
        publisher.undeclare()  # type: ignore[no-untyped-call]
        close_session(session)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    modes = {"baseline": _baseline, "subscribe": _subscribe, "daemon": _daemon, "publish": _publish}
    if not argv or argv[0] not in modes:
        print(f"usage: python -m wmr_drive.tools.bench.probes {{{','.join(modes)}}} ...", file=sys.stderr)
        return 2
    return modes[argv[0]](argv[1:])


if __name__ == "__main__":
    sys.exit(main())
