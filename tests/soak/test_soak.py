"""Long-run safety: lock-step soaks with random faults and resets (tests/soak/soak_run.py).

10 minutes of robot time on the simulated ODrive robot runs in `make test`; the 10-hour soaks on
each drive family run with `pytest -m soak`. Both assert: every fault stopped every drive
within its deadline (on the drives' own commands), the daemon re-armed after each one,
tracemalloc growth under 1 MiB after the warm-up, no new threads or file descriptors.
"""

from __future__ import annotations

import os
import threading
import tracemalloc
from pathlib import Path

import pytest

from tests.soak.soak_run import FAULTS, Soak
from wmr_drive.cli.app import simulate
from wmr_drive.config import load

REPO = Path(__file__).resolve().parents[2]
DIAGONAL = {"kind": "line", "start": [0, 0], "end": [3, 3], "speed": 0.3}
MIB = 1 << 20

# config -> (how often the drive reports its errors [s], the drives' own protection [s], the faults
# that cut the daemon off from the drives)
BACKENDS = {
    "sim.yaml": (0.1, 0.5, frozenset({"drop all", "bus stopped"})),  # heartbeat 100 ms; watchdog 0.5 s
    "sim-cia402.yaml": (0.01, 0.25 + 0.05, frozenset({"drop all", "bus stopped"})),  # EMCY; consumer + quick stop
    "sim-roboclaw.yaml": (0.1, 0.5, frozenset({"bus stopped"})),  # status every 10th cycle; serial timeout
}


def soak(config_name: str, duration_s: float, seed: int) -> Soak:
    cfg = load(REPO / "config" / config_name)
    error_report_s, own_timeout_s, cut_off = BACKENDS[config_name]
    hook = Soak(duration_s=duration_s, seed=seed, feedback_timeout_s=cfg.safety.feedback_timeout_s,
                error_report_s=error_report_s, own_timeout_s=own_timeout_s, cut_off=cut_off,
                period_s=1.0 / cfg.control.rate_hz)
    threads_before = threading.active_count()
    tracemalloc.start()
    try:
        simulate(cfg, DIAGONAL, duration_s, on_cycle=hook)
    finally:
        tracemalloc.stop()
    assert threading.active_count() == threads_before
    return hook


def check(hook: Soak, duration_s: float) -> None:
    v = hook.verdict
    assert v.problems == [], "\n".join(v.problems[:20])
    assert v.episodes >= duration_s / 30  # an episode every ~10 s: faults really were injected and cleared
    assert set(v.faults) == set(FAULTS), f"never injected: {set(FAULTS) - set(v.faults)}"
    assert v.memory_growth_b is not None and v.memory_growth_b < MIB, f"memory grew {v.memory_growth_b} B"
    assert v.threads is not None and v.threads[1] <= v.threads[0]
    assert v.fds is not None and v.fds[1] <= v.fds[0]


@pytest.mark.timeout(600)  # about a minute; far more on a loaded machine
def test_ten_minutes_of_random_faults_and_resets_on_the_odrive_robot() -> None:
    hook = soak("sim.yaml", 600.0, seed=15)
    check(hook, 600.0)


@pytest.mark.soak
@pytest.mark.timeout(4 * 3600)
@pytest.mark.parametrize("config_name", sorted(BACKENDS))
def test_ten_hours_of_random_faults_and_resets(config_name: str) -> None:
    seed = int(os.environ.get("WMR_SOAK_SEED", "15"))
    hook = soak(config_name, 36_000.0, seed=seed)
    check(hook, 36_000.0)
