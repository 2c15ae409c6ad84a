"""Fake drives and ports for tests of the control loop: no CAN, no serial, no simulator.

`FakeDrive` implements `drivers.base.WheelDrive` and `FakePort` implements `drivers.base.Port`.
Both append every call to one shared `calls` list as (who, method, args), so a test can check
the order of everything the loop did in a cycle. What the drives report is scripted: a test
sets `feedback` / `status` directly, or lets `FakePort.poll` deliver a fresh reading and a
heartbeat from every drive that is not `silent` (a drive asked to enable becomes armed on the
poll after the request, as a real one does once it confirms closed loop).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

from drivers.base import LINK_OK, DriveStatus, LinkStatus, WheelFeedback

Call = tuple[str, str, tuple[Any, ...]]

__all__ = ["Call", "FakeDrive", "FakePort", "calls_of", "fake_pair"]


class FakeDrive:
    """A scripted wheel drive that records every call."""

    def __init__(self, name: str, calls: list[Call] | None = None) -> None:
        self.name = name
        self.calls: list[Call] = calls if calls is not None else []
        self.feedback_value: WheelFeedback | None = None
        self.status_value = DriveStatus(armed=False, state="IDLE", error_code=0, error_text="", alive_stamp_s=None)
        self.angle_rad = 0.0  # integrates the commanded speed on every delivered reading
        self.speed_rad_s = 0.0  # the last commanded speed (the fake follows it at once)
        self.silent = False  # FakePort.poll delivers nothing from this drive
        self.enabling = False  # request_enable was called; armed on the next delivered heartbeat
        self.error: tuple[int, str] | None = None  # (code, text) reported from the next heartbeat until cleared
        self.raises: dict[str, BaseException] = {}  # method name -> exception that method raises

    def _record(self, method: str, *args: Any) -> None:
        self.calls.append((self.name, method, args))
        exc = self.raises.get(method)
        if exc is not None:
            raise exc

    # ---- the WheelDrive protocol
    def request_enable(self, now_s: float) -> None:
        self._record("request_enable", now_s)
        self.enabling = True
        self.status_value = dataclasses.replace(self.status_value, armed=False, state="ARMING",
                                                error_code=0, error_text="")

    def set_wheel_speed(self, wheel_speed_rad_s: float, now_s: float) -> None:
        self._record("set_wheel_speed", wheel_speed_rad_s, now_s)
        self.speed_rad_s = wheel_speed_rad_s if self.status_value.armed else 0.0

    def feedback(self) -> WheelFeedback | None:
        self.calls.append((self.name, "feedback", ()))
        return self.feedback_value

    def status(self) -> DriveStatus:
        self.calls.append((self.name, "status", ()))
        return self.status_value

    def disable(self, now_s: float) -> None:
        self._record("disable", now_s)
        self.enabling = False
        self.speed_rad_s = 0.0
        self.status_value = dataclasses.replace(self.status_value, armed=False, state="IDLE")

    def forget_commands(self) -> None:
        self._record("forget_commands")

    # ---- scripting
    def deliver(self, now_s: float, dt_s: float) -> None:
        """A fresh reading and a heartbeat stamped now_s, as a port's poll would hand over."""
        self.angle_rad += self.speed_rad_s * dt_s
        self.feedback_value = WheelFeedback(self.angle_rad, self.speed_rad_s, now_s)
        code, text = self.error if self.error is not None else (0, "")
        armed = not code and (self.status_value.armed or self.enabling)
        self.enabling = self.enabling and not armed and not code
        state = "CLOSED_LOOP" if armed else ("ERROR" if code else "IDLE")
        self.status_value = DriveStatus(armed, state, code, text, alive_stamp_s=now_s)


class FakePort:
    """A link that, on every poll, makes its (non-silent) drives deliver a reading and a heartbeat."""

    def __init__(self, name: str, drives: Sequence[FakeDrive] = (), calls: list[Call] | None = None) -> None:
        self.name = name
        self.drives = list(drives)
        self.calls: list[Call] = calls if calls is not None else []
        self.counter_values: dict[str, int] = {"bad_frames": 0, "ignored_frames": 0}
        self.link = LINK_OK  # what link_status() reports (scripted)
        self._last_poll_s: float | None = None

    def poll(self, now_s: float) -> None:
        self.calls.append((self.name, "poll", (now_s,)))
        dt_s = 0.0 if self._last_poll_s is None else now_s - self._last_poll_s
        self._last_poll_s = now_s
        for drive in self.drives:
            if not drive.silent:
                drive.deliver(now_s, dt_s)

    def end_cycle(self, now_s: float) -> None:
        self.calls.append((self.name, "end_cycle", (now_s,)))

    def counters(self) -> dict[str, int]:
        return dict(self.counter_values)

    def link_status(self) -> LinkStatus:
        return self.link

    def close(self) -> None:
        self.calls.append((self.name, "close", ()))


def fake_pair() -> tuple[FakeDrive, FakeDrive, FakePort, list[Call]]:
    """Right and left fake drives on one fake port, all recording into one list."""
    calls: list[Call] = []
    right = FakeDrive("right", calls)
    left = FakeDrive("left", calls)
    port = FakePort("port", [right, left], calls)
    return right, left, port, calls


def calls_of(calls: Sequence[Call], *, reads: bool = False) -> list[tuple[str, str]]:
    """(who, method) of each call; the feedback/status reads left out unless `reads`."""
    return [(who, method) for who, method, _ in calls if reads or method not in ("feedback", "status")]

