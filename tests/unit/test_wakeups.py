"""Publishers woken at their own rate by the control thread (wmr_drive.runtime.wakeups)."""

from __future__ import annotations

import threading

import pytest

from wmr_drive.runtime.wakeups import FanOutEvent, SampleWakeups

LOOP_PERIOD_S = 0.01


def _woken_cycles(wakeups: SampleWakeups, period_s: float, times_s: list[float]) -> list[int]:
    """Indices of the cycles (at `times_s`) after which the consumer's event was set."""
    event = wakeups.add(period_s)
    woken = []
    for k, t_s in enumerate(times_s):
        wakeups.after_cycle(t_s)
        if event.is_set():
            woken.append(k)
            event.clear()  # the consumer took it
    return woken


def test_a_50_hz_consumer_of_a_100_hz_loop_is_woken_every_other_cycle_despite_jitter() -> None:
    # Cycles start 0.1 .. 4 ms late, in no order: the consumer still gets every second one.
    lateness_s = [0.0004, 0.0031, 0.0001, 0.0040, 0.0022, 0.0002, 0.0039, 0.0001, 0.0015, 0.0033]
    times_s = [k * LOOP_PERIOD_S + late for k, late in enumerate(lateness_s)]
    assert _woken_cycles(SampleWakeups(LOOP_PERIOD_S), 0.02, times_s) == [0, 2, 4, 6, 8]


def test_period_zero_wakes_after_every_cycle_and_a_consumer_at_the_loop_rate_too() -> None:
    times_s = [k * LOOP_PERIOD_S for k in range(6)]
    assert _woken_cycles(SampleWakeups(LOOP_PERIOD_S), 0.0, times_s) == [0, 1, 2, 3, 4, 5]
    assert _woken_cycles(SampleWakeups(LOOP_PERIOD_S), LOOP_PERIOD_S, times_s) == [0, 1, 2, 3, 4, 5]


def test_after_a_stall_the_grid_restarts_at_the_next_cycle_without_a_burst() -> None:
    # 0, 10, 20 ms, then a 200 ms stall: the next cycle is woken, then every 20 ms from it.
    times_s = [0.0, 0.01, 0.02, 0.22, 0.23, 0.24, 0.25, 0.26]
    assert _woken_cycles(SampleWakeups(LOOP_PERIOD_S), 0.02, times_s) == [0, 2, 3, 5, 7]


def test_consumers_have_their_own_rates_and_a_late_one_starts_at_its_first_cycle() -> None:
    wakeups = SampleWakeups(LOOP_PERIOD_S)
    fast, slow = wakeups.add(0.02), wakeups.add(0.5)
    seen: dict[str, list[int]] = {"fast": [], "slow": [], "late": []}
    late = None
    for k in range(101):
        if k == 30:
            late = wakeups.add(0.1)
        wakeups.after_cycle(k * LOOP_PERIOD_S)
        for name, event in (("fast", fast), ("slow", slow), ("late", late)):
            if event is not None and event.is_set():
                seen[name].append(k)
                event.clear()
    assert seen["fast"] == list(range(0, 101, 2))
    assert seen["slow"] == [0, 50, 100]
    assert seen["late"] == [30, 40, 50, 60, 70, 80, 90, 100]


def test_a_negative_or_nan_period_is_refused() -> None:
    wakeups = SampleWakeups(LOOP_PERIOD_S)
    for bad in (-0.01, float("nan")):
        with pytest.raises(ValueError, match="period_s"):
            wakeups.add(bad)


def test_a_fan_out_event_sets_each_follower_and_one_follower_may_follow_several() -> None:
    state_changed, finished = FanOutEvent(), FanOutEvent()
    status_thread = state_changed.follow()
    main_thread = threading.Event()
    assert state_changed.follow(main_thread) is main_thread
    finished.follow(main_thread)
    state_changed.set()
    assert state_changed.is_set() and status_thread.is_set() and main_thread.is_set()
    status_thread.clear()  # one consumer's clear hides nothing from the others
    assert main_thread.is_set() and state_changed.is_set()
    main_thread.clear()
    finished.set()
    assert main_thread.is_set() and not status_thread.is_set()


def test_a_thread_waiting_on_a_follower_wakes_when_the_source_is_set() -> None:
    source = FanOutEvent()
    follower = source.follow()
    woke = threading.Event()
    waiter = threading.Thread(target=lambda: follower.wait(10.0) and woke.set())
    waiter.start()
    source.set()
    waiter.join(10.0)
    assert woke.is_set()


def test_deferred_wakeups_are_noted_by_the_cycle_and_set_only_by_flush() -> None:
    wakeups = SampleWakeups(LOOP_PERIOD_S)
    event = wakeups.add(0.02)
    wakeups.deferred = True
    wakeups.after_cycle(0.0)
    assert not event.is_set()  # due, but not yet woken
    wakeups.flush()
    assert event.is_set()
    event.clear()
    wakeups.after_cycle(0.01)  # not due: flush sets nothing
    wakeups.flush()
    assert not event.is_set()
    wakeups.after_cycle(0.02)
    wakeups.flush()
    assert event.is_set()


def test_a_call_consumer_is_called_by_the_cycle_at_its_rate_and_after_the_events_when_deferred() -> None:
    wakeups = SampleWakeups(LOOP_PERIOD_S)
    order: list[str] = []
    event = wakeups.add(0.02)
    call = wakeups.add_call(0.02, lambda: order.append("call" if event.is_set() else "call-before-event"))
    wakeups.after_cycle(0.0)  # not deferred (lock-step): called inline
    assert order == ["call"]
    event.clear()
    wakeups.deferred = True
    for k in range(1, 5):
        wakeups.after_cycle(k * LOOP_PERIOD_S)
        assert len(order) == (k + 1) // 2  # noted, not called, until flush
        wakeups.flush()
        event.clear()
    assert order == ["call"] * 3  # at 0, 20 and 40 ms; each after the events were set
    wakeups.remove(call)
    wakeups.after_cycle(0.06)
    wakeups.flush()
    assert order == ["call"] * 3 and event.is_set()  # removed: the event consumer goes on


def test_a_cancelled_call_is_not_made_even_from_a_list_the_cycle_already_holds() -> None:
    wakeups = SampleWakeups(LOOP_PERIOD_S)
    calls: list[int] = []
    call = wakeups.add_call(0.0, lambda: calls.append(1))
    wakeups.deferred = True
    wakeups.after_cycle(0.0)  # noted as due
    wakeups.remove(call)  # e.g. the telemetry stopping between the cycle and the flush
    wakeups.flush()
    assert calls == []
    with pytest.raises(ValueError, match="period_s"):
        wakeups.add_call(-1.0, lambda: None)
