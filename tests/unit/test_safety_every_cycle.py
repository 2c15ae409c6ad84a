"""Every control cycle runs every safety check (issue 19: speed is never bought with skipped checks).

The loop (runtime.control.ControlCore around core.state_machine) on fake drives: the supervisor's
per-wheel checks (core.safety.drive_fault: heartbeat, drive error, armed; feedback_fault: stale or
non-finite feedback) are counted in every cycle, armed or arming, and the limiter (which refuses
non-finite commands) in every armed one. Then each kind of fault, injected at each of several
consecutive cycles, stops the wheels in that very cycle: a loop that checked every second or
third cycle, or only on some phase of its own, fails one of them.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from typing import Any

import pytest

from drivers.base import WheelFeedback
from tests.unit.test_state_machine import LINE
from tests.unit.test_state_machine_loop import Loop, speeds
from wmr_drive.core import safety
from wmr_drive.core.limits import Limiter
from wmr_drive.core.state_machine import StartTrajectory, State

CYCLES = 150  # 1.5 s: arming, then tracking the line (1 m at 0.2 m/s takes longer)


def _counting(monkeypatch: pytest.MonkeyPatch, counts: Counter[tuple[str, str]], name: str) -> None:
    """Replace core.safety.<name> (wheel_fault calls it through the module) with a counting wrapper."""
    original: Callable[..., str | None] = getattr(safety, name)

    def counted(wheel: str, *args: Any, **kwargs: Any) -> str | None:
        counts[(name, wheel)] += 1
        return original(wheel, *args, **kwargs)

    monkeypatch.setattr(safety, name, counted)


def _tracking_loop() -> Loop:
    loop = Loop()
    loop.core.submit(StartTrajectory(loop.core.validate_trajectory(LINE)))
    return loop


def test_each_cycle_checks_both_drives_and_both_feedbacks_and_limits_every_armed_command(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    counts: Counter[tuple[str, str]] = Counter()
    _counting(monkeypatch, counts, "drive_fault")
    _counting(monkeypatch, counts, "feedback_fault")
    limit = Limiter.apply
    limited = [0]

    def counted_apply(self: Limiter, *args: Any, **kwargs: Any) -> Any:
        limited[0] += 1
        return limit(self, *args, **kwargs)

    monkeypatch.setattr(Limiter, "apply", counted_apply)
    loop = _tracking_loop()
    checked_cycles = armed_cycles = 0
    for k in range(CYCLES):
        before = counts.copy()
        limited_before = limited[0]
        state_before = loop.core.state
        loop.cycle()
        if k == 0:
            continue  # the very first cycle only asks the drives to enable: nothing to check yet
        new = counts - before
        for check in ("drive_fault", "feedback_fault"):
            for wheel in ("right", "left"):
                assert new[(check, wheel)] >= 1, f"cycle {k} ({state_before} -> {loop.core.state}): no {check} {wheel}"
        checked_cycles += 1
        if loop.core.state in (State.IDLE, State.TRACKING, State.TELEOP):
            assert limited[0] > limited_before, f"cycle {k}: the armed command was not limited"
            armed_cycles += 1
    assert loop.core.state == State.TRACKING and loop.core.fault is None
    assert checked_cycles == CYCLES - 1 and armed_cycles >= CYCLES - 3


def _inject_nan_feedback(loop: Loop) -> None:
    loop.right.silent = True  # the port hands over no fresh reading from it: the one below stays
    loop.right.feedback_value = WheelFeedback(math.nan, 0.0, round(loop.t_s + 0.01, 9))


def _inject_drive_error(loop: Loop) -> None:
    loop.left.error = (0x40, "MOTOR_FAILED")  # reported by the heartbeat the next poll delivers


FAULTS: dict[str, tuple[Callable[[Loop], None], float, str]] = {
    # name: (inject before the cycle, that cycle's dt [s], what the fault names)
    "non-finite feedback": (_inject_nan_feedback, 0.01, "right wheel: non-finite feedback"),
    "drive error": (_inject_drive_error, 0.01, "left drive: error"),
    "loop stall": (lambda loop: None, 0.25, "control loop stalled"),
}


@pytest.mark.parametrize("fault", sorted(FAULTS))
@pytest.mark.parametrize("at_cycle", range(40, 46))  # six consecutive cycles while tracking
def test_a_fault_in_any_cycle_zeroes_both_wheels_in_that_same_cycle(fault: str, at_cycle: int) -> None:
    inject, dt_s, cause = FAULTS[fault]
    loop = _tracking_loop()
    for _ in range(at_cycle):
        loop.cycle()
    assert loop.core.state == State.TRACKING
    assert any(abs(v) > 0.0 for _, v in speeds(loop.cycle()))  # moving in the cycle before
    inject(loop)
    calls = loop.cycle(dt_s)
    assert loop.core.state == State.FAULT and cause in (loop.core.fault or "")
    sent = speeds(calls)
    assert sent and all(v == 0.0 for _, v in sent), sent  # zero to both wheels, in this cycle
    assert {who for who, _ in sent} == {"right", "left"}
    assert [(who, method) for who, method, _ in calls if method == "disable"] == [("right", "disable"),
                                                                                ("left", "disable")]
