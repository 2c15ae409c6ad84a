"""Where the daemon's cycle compute goes, for `wmr-drive bench`: read / update / write / publish,
and the part of it spent inside python-can.

`PhaseTimer.install(core)` wraps, on the instances only (the classes are untouched), three
methods of a running `ControlCore` and the `recv`/`send` of the python-can bus under each of its
CAN ports. Per cycle it stamps `time.perf_counter()` at the boundaries and records:

- ``read``: from the start of `cycle` to the state machine's `step` (poll the ports, take each
  drive's feedback and status, take the queued commands);
- ``update``: the state machine's `step` (odometry, commands, safety checks, controller, limiter);
- ``write``: from the end of `step` to `_publish` (the drive calls and wheel speeds, each port's
  `end_cycle`, the commands' answers);
- ``publish``: `_publish` to the end of `cycle` (the sample handed over, publishers woken);
- ``python_can``: the time spent inside the bus's own `recv` and `send` during the cycle (for
  python-can's socketcand client that is its select, socket calls and ASCII formatting and
  parsing: what a robot on SocketCAN would not pay in that form); ``python_can_recv`` and
  ``python_can_send`` split it between the two.

The wrappers cost a few perf_counter calls and three extra Python calls per cycle plus one per
frame (about 1-3 µs on this machine), which the cycle compute of the same run includes.
"""

from __future__ import annotations

import math
import time
from array import array
from collections.abc import Callable
from typing import Any

import numpy as np

PHASES = ("read", "update", "write", "publish", "python_can", "python_can_recv", "python_can_send")


class PhaseTimer:
    """Ring buffers of the last `window` cycles' phase durations [s]; summaries in µs."""

    def __init__(self, window: int = 8192, clock: Callable[[], float] = time.perf_counter) -> None:
        self._window = window
        self._clock = clock
        self._buffers = {name: array("d", bytes(8 * window)) for name in PHASES}
        self._index = 0
        self.cycles = 0
        self._mark_cycles = 0
        # This cycle's boundaries [s, perf_counter] and its python-can time [s].
        self._t_step0 = math.nan
        self._t_step1 = math.nan
        self._t_pub0 = math.nan
        self._can_s = 0.0
        self._can_recv_s = 0.0  # of it in recv (select, socket read, ASCII parsing), the rest in send
        self._in_cycle = False
        self._bus_only = False  # install_bus_only: cycles end at end_cycle, no phase boundaries

    def mark(self) -> None:
        """The measured phase starts now."""
        self._mark_cycles = self.cycles

    def install(self, core: Any) -> None:
        """Wrap `core.cycle`, `core.machine.step`, `core._publish` and each CAN port's bus."""
        clock = self._clock
        cycle, step, publish = core.cycle, core.machine.step, core._publish

        def timed_cycle(now_s: float) -> None:
            self._t_step0 = self._t_step1 = self._t_pub0 = math.nan
            self._can_s = self._can_recv_s = 0.0
            self._in_cycle = True
            t0 = clock()
            try:
                cycle(now_s)
            finally:
                self._in_cycle = False
            self._record(t0, clock())

        def timed_step(*args: Any, **kwargs: Any) -> Any:
            self._t_step0 = clock()
            try:
                return step(*args, **kwargs)
            finally:
                self._t_step1 = clock()

        def timed_publish(*args: Any, **kwargs: Any) -> Any:
            self._t_pub0 = clock()
            return publish(*args, **kwargs)

        core.cycle = timed_cycle
        core.machine.step = timed_step
        core._publish = timed_publish
        self._wrap_buses(core)

    def install_bus_only(self, core: Any) -> None:
        """Only python-can's share, for a compiled `ControlCore` (`make fast`), whose methods
        cannot be wrapped: each CAN port's bus (a python-can object) is, and `end_cycle(compute_s)`,
        called with each cycle's compute time (the loop statistics' `record`), closes the cycle.
        The read / update / write / publish split is then not measured (NaN)."""
        self._bus_only = True
        self._in_cycle = True
        self._wrap_buses(core)

    def _wrap_buses(self, core: Any) -> None:
        """Time the `recv` and `send` of the python-can bus under each of `core`'s CAN ports."""
        for port in core.ports:
            bus = getattr(port, "bus", None)
            if bus is not None and hasattr(bus, "recv") and hasattr(bus, "send"):
                bus.recv = self._timed(bus.recv, recv=True)
                bus.send = self._timed(bus.send, recv=False)

    def end_cycle(self, compute_s: float) -> None:
        """Bus-only mode: the cycle that just ended computed for `compute_s` [s]."""
        if not self._bus_only:
            return
        i = self._index
        b = self._buffers
        for name in ("read", "update", "write"):
            b[name][i] = math.nan
        b["publish"][i] = compute_s  # the whole cycle, so that the totals below stay right
        b["python_can"][i] = self._can_s
        b["python_can_recv"][i] = self._can_recv_s
        b["python_can_send"][i] = self._can_s - self._can_recv_s
        self._can_s = self._can_recv_s = 0.0
        self._index = (i + 1) % self._window
        self.cycles += 1

    def _timed(self, method: Callable[..., Any], *, recv: bool) -> Callable[..., Any]:
        clock = self._clock

        def timed(*args: Any, **kwargs: Any) -> Any:
            if not self._in_cycle:  # e.g. the port's close(): not a cycle's
                return method(*args, **kwargs)
            t0 = clock()
            try:
                return method(*args, **kwargs)
            finally:
                elapsed_s = clock() - t0
                self._can_s += elapsed_s
                if recv:
                    self._can_recv_s += elapsed_s

        return timed

    def _record(self, t0: float, t1: float) -> None:
        if not (t0 <= self._t_step0 <= self._t_step1 <= self._t_pub0 <= t1):
            return  # a cycle that did not pass every boundary (the shutdown's): not a phase sample
        i = self._index
        b = self._buffers
        b["read"][i] = self._t_step0 - t0
        b["update"][i] = self._t_step1 - self._t_step0
        b["write"][i] = self._t_pub0 - self._t_step1
        b["publish"][i] = t1 - self._t_pub0
        b["python_can"][i] = self._can_s
        b["python_can_recv"][i] = self._can_recv_s
        b["python_can_send"][i] = self._can_s - self._can_recv_s
        self._index = (i + 1) % self._window
        self.cycles += 1

    def phase_summary(self) -> dict[str, float]:
        """p50 and p99 [µs] of each phase over the cycles since `mark` (the last `window` at most),
        plus the p50 share of python-can in the whole cycle [%]."""
        n = min(self.cycles - self._mark_cycles, self._window)
        out: dict[str, float] = {"phase_cycles": float(n)}
        if n <= 0:
            for name in PHASES:
                out[f"{name}_p50_us"] = out[f"{name}_p99_us"] = 0.0
            out["python_can_share_pct"] = 0.0
            return out
        data = {name: self._last(name, n) for name in PHASES}
        for name, values in data.items():
            p50, p99 = np.percentile(values, [50, 99])
            out[f"{name}_p50_us"] = float(p50 * 1e6)
            out[f"{name}_p99_us"] = float(p99 * 1e6)
        if self._bus_only:
            for name in ("read", "update", "write", "publish"):
                out[f"{name}_p50_us"] = out[f"{name}_p99_us"] = math.nan
            total = data["publish"]
        else:
            total = data["read"] + data["update"] + data["write"] + data["publish"]
        share = data["python_can"] / np.where(total > 0, total, np.inf)
        out["python_can_share_pct"] = float(np.percentile(share, 50) * 100.0)
        out["without_python_can_p50_us"] = float(np.percentile(total - data["python_can"], 50) * 1e6)
        return out

    def _last(self, name: str, n: int) -> np.ndarray:
        """The last `n` values of one phase, in time order."""
        data = np.roll(np.frombuffer(self._buffers[name], dtype=np.float64).copy(), -self._index)
        return data[data.size - n:]
