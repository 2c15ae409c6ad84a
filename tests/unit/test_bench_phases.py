"""The bench's cycle split (wmr_drive.tools.bench.phases): boundaries and python-can's share, on a
fake core with a fake clock (no timing of real code here)."""

from __future__ import annotations

from typing import Any

import pytest

from wmr_drive.tools.bench.phases import PhaseTimer


class FakeClock:
    def __init__(self) -> None:
        self.t_s = 0.0

    def __call__(self) -> float:
        return self.t_s

    def spend(self, seconds: float) -> None:
        self.t_s += seconds


class FakeBus:
    def __init__(self, clock: FakeClock) -> None:
        self.clock = clock

    def recv(self, timeout: float | None = None) -> None:
        self.clock.spend(7e-6)

    def send(self, msg: Any, timeout: float | None = None) -> None:
        self.clock.spend(5e-6)


class FakePort:
    def __init__(self, bus: FakeBus) -> None:
        self.bus = bus


class FakeMachine:
    def __init__(self, clock: FakeClock) -> None:
        self.clock = clock

    def step(self, inputs: Any, commands: Any = ()) -> str:
        self.clock.spend(40e-6)
        return "outputs"


class FakeCore:
    """The shape ControlCore.cycle has: read (bus recv), step, write (bus send), publish."""

    def __init__(self, clock: FakeClock) -> None:
        self.clock = clock
        self.bus = FakeBus(clock)
        self.ports = (FakePort(self.bus),)
        self.machine = FakeMachine(clock)
        self.published: list[str] = []

    def cycle(self, now_s: float) -> None:
        self.clock.spend(3e-6)
        self.bus.recv(timeout=0)  # 7 µs in python-can
        self.bus.recv(timeout=0)  # 7 µs
        out = self.machine.step(None, ())
        self.clock.spend(2e-6)
        self.bus.send(None)  # 5 µs
        self.bus.send(None)  # 5 µs
        self._publish(out)

    def _publish(self, sample: str) -> None:
        self.clock.spend(1e-6)
        self.published.append(sample)


def test_each_phase_is_the_time_between_its_boundaries_and_python_can_is_summed_inside_the_cycle() -> None:
    clock = FakeClock()
    core = FakeCore(clock)
    timer = PhaseTimer(clock=clock)
    timer.install(core)
    core.bus.recv(timeout=0)  # outside any cycle (e.g. a port's close): not counted
    timer.mark()
    for k in range(5):
        core.cycle(k * 0.01)
    s = timer.phase_summary()
    assert core.published == ["outputs"] * 5  # the wrapped methods still do their work
    assert s["phase_cycles"] == 5
    assert s["read_p50_us"] == pytest.approx(3 + 7 + 7)
    assert s["update_p50_us"] == pytest.approx(40)
    assert s["write_p50_us"] == pytest.approx(2 + 5 + 5)
    assert s["publish_p50_us"] == pytest.approx(1)
    assert s["python_can_p50_us"] == pytest.approx(24)
    assert s["python_can_share_pct"] == pytest.approx(100 * 24 / 70)
    assert s["without_python_can_p50_us"] == pytest.approx(70 - 24)


def test_cycles_before_the_mark_and_cycles_that_never_publish_are_left_out() -> None:
    clock = FakeClock()
    core = FakeCore(clock)
    original_step = core.machine.step
    fail = [False]

    def step(*args: Any) -> Any:
        out = original_step(*args)
        if fail[0]:
            raise RuntimeError("boom")
        return out

    core.machine.step = step  # type: ignore[method-assign]
    timer = PhaseTimer(clock=clock)
    timer.install(core)
    core.cycle(0.0)
    timer.mark()
    assert timer.phase_summary()["phase_cycles"] == 0  # the one before the mark
    fail[0] = True
    with pytest.raises(RuntimeError):
        core.cycle(0.01)  # never reaches _publish
    fail[0] = False
    core.cycle(0.02)
    assert timer.phase_summary()["phase_cycles"] == 1
