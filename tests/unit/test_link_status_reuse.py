"""The per-cycle link status is handed over as one object until it changes (drivers.can_port,
wmr_drive.core.link_watch): no LinkStatus built per cycle, and the watch sees every change."""

from __future__ import annotations

import uuid

import can

from drivers.base import LINK_CONNECTED, DriveStatus
from drivers.can_port import CanPort
from wmr_drive.core.link_watch import LinkWatch

ALIVE = DriveStatus(armed=True, state="CLOSED_LOOP", error_code=0, error_text="", alive_stamp_s=0.0)


def test_the_same_status_object_until_a_field_changes_then_a_new_one_with_it() -> None:
    port = CanPort(can.Bus(interface="virtual", channel=f"reuse-{uuid.uuid4().hex[:8]}"))
    try:
        first = port.link_status()
        assert first.state == LINK_CONNECTED and port.link_status() is first
        port.bus_offs += 1  # what an error frame reporting a bus-off does
        second = port.link_status()
        assert second is not first and second.bus_offs == 1 and first.bus_offs == 0
        assert port.link_status() is second
        port.bus.shutdown()  # the next poll fails: the link is lost
        port.poll(1.0)
        lost = port.link_status()
        assert lost is not second and lost.state != LINK_CONNECTED and lost.losses == 1 and lost.error
    finally:
        port.close()


def test_the_watch_reports_a_bus_off_and_a_loss_handed_over_as_new_objects() -> None:
    port = CanPort(can.Bus(interface="virtual", channel=f"reuse-{uuid.uuid4().hex[:8]}"))
    watch = LinkWatch()
    try:
        for k in range(3):  # unchanged: no news
            events = watch.update((port.link_status(),), 0.01 * k, ALIVE, ALIVE)
            assert events.cause is None and not events.came_back
        port.bus_offs += 1
        events = watch.update((port.link_status(),), 0.04, ALIVE, ALIVE)
        assert events.cause is not None and "bus-off" in events.cause
        assert watch.update((port.link_status(),), 0.05, ALIVE, ALIVE).cause is None  # seen once
        port.bus.shutdown()
        port.poll(0.06)
        events = watch.update((port.link_status(),), 0.06, ALIVE, ALIVE)
        assert events.cause is not None and "lost" in events.cause
    finally:
        port.close()
