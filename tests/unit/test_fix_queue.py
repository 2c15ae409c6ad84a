"""The pose-fix queue between the network threads and the control thread (runtime.control.ControlCore).

A source faster than the loop can apply, or a flood, must neither build a backlog (every later fix
would arrive stale) nor be dropped silently: the newest fixes are applied, the rest counted.
"""

from __future__ import annotations

from tests.unit.synthetic_drive import params as localization_params
from tests.unit.test_state_machine_loop import Loop
from wmr_drive.core.localization import PoseFix
from wmr_drive.runtime.control import MAX_FIXES_PER_CYCLE, MAX_QUEUED_FIXES


def _fix(x_m: float, t_s: float) -> PoseFix:
    return PoseFix(x_m, 0.0, None, t_s, 0.01, None, "test")


def test_a_flood_of_fixes_applies_the_newest_and_counts_the_rest() -> None:
    loop = Loop(localization=localization_params())
    loop.arm()
    for _ in range(5):
        loop.cycle()
    n = 1000
    for i in range(n):
        loop.core.submit_fix(_fix(0.001 * i, loop.t_s - 0.005))
    loop.cycle()
    loc = loop.core.localization_status()
    assert loc is not None and loc.too_old == 0
    # The first three (they agree) give the first pose (not counted as accepted); the gate may refuse
    # some of the others (their positions differ by millimetres: accepted).
    initial = loop.core.machine.localizer.params.initial_fixes if loop.core.machine.localizer else 0
    assert initial == 3 and loc.accepted + loc.rejected == MAX_FIXES_PER_CYCLE - initial
    assert loop.core.status().counters["dropped_fixes"] == n - MAX_FIXES_PER_CYCLE
    assert len(loop.core._fixes) == 0 and n > MAX_QUEUED_FIXES
    # The newest were applied: the filter's position is the last fix's, not the first's.
    assert loop.core.machine.localizer is not None
    assert loop.core.machine.localizer.estimator.x[0] > 0.9


def test_at_the_loop_rate_nothing_is_dropped() -> None:
    loop = Loop(localization=localization_params())
    loop.arm()
    for _ in range(50):
        loop.core.submit_fix(_fix(0.0, loop.t_s - 0.005))
        loop.cycle()
    loc = loop.core.localization_status()
    assert loc is not None and loc.accepted == 47  # the first three give the first pose
    assert "dropped_fixes" not in loop.core.status().counters
