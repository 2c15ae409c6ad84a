"""The `realtime` marker, applied by location: `make test` runs these tests serially after the rest.

A real-time test (a daemon subprocess, the socketcand hub, wall-clock timeouts) judges what happens
within deadlines of tens of milliseconds, which a busy neighbour on a 2-core machine can stretch;
everything else (unit, lock-step, simulated time) is independent of the clock and runs under
pytest-xdist. A module or test elsewhere may mark itself `realtime`; a test or module in a
realtime location that does not depend on the wall clock (lock-step, or judging no timing) is
marked `clock_free` and stays in the parallel phase.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from wmr_drive.core.state_machine_types import State

TESTS = Path(__file__).resolve().parent
REALTIME_DIRS = ("system",)  # every test there runs the daemon or telemetry in real time
REALTIME_MODULES = frozenset({  # modules elsewhere whose tests wait on real time
    "integration/test_drive_side_protection.py",
    "integration/test_link_loss_over_hub.py",
    "integration/test_odrive06_over_hub.py",
    "integration/test_process_endings.py",
    "integration/test_run_over_hub.py",
    "sim/test_clock_runner.py",
    "sim/test_hub.py",
    "sim/test_reboot_and_drop.py",
    "sim/test_roboclaw_sim.py",
})


def is_realtime(path: Path) -> bool:
    """True for a test module under REALTIME_DIRS or in REALTIME_MODULES."""
    rel = path.resolve().relative_to(TESTS).as_posix()
    return rel in REALTIME_MODULES or rel.split("/", 1)[0] in REALTIME_DIRS


@pytest.hookimpl(tryfirst=True)  # before -m selects: the marker must be there when it does
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if is_realtime(item.path) and item.get_closest_marker("clock_free") is None:
            item.add_marker(pytest.mark.realtime)


@pytest.fixture(autouse=True)
def _state_changes_follow_the_diagram(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every state change of every test is one of wmr_drive.core.state_transitions.TRANSITIONS, the
    diagram the docs draw (docs/building-docs.md): a new transition must be added there."""
    from wmr_drive.core.state_machine import StateMachine
    from wmr_drive.core.state_transitions import allowed

    original = StateMachine.set_state

    def checked(self: StateMachine, state: State) -> None:
        assert allowed(self.state, state), f"state change {self.state} -> {state} is not in TRANSITIONS"
        original(self, state)

    monkeypatch.setattr(StateMachine, "set_state", checked)
