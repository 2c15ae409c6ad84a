"""`wmr-drive run` against `wmr-drive sim` emulating ODrive 0.6 axes, over the socketcand hub.

A third client (this test) watches the bus: detection (Get_Version requests and replies), the
watchdog set-up (RxSdo/TxSdo), what the daemon sends before it knows the firmware, and the
fault paths named by 0.6 error bits. python-can's socketcand client sends an RTR request as an
empty data frame, which 0.6 accepts as a request too.
"""

from __future__ import annotations

import json
import struct
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from sim_bus.hub import fault_command
from sim_bus.odrive.endpoints06 import flat_endpoints_document
from tests.integration.hub_helpers import REPO, Frame, Observer, sim_hub_process, start, stop

HUB_YAML = str(REPO / "config" / "sim-hub.yaml")
DIAGONAL = json.dumps({"kind": "line", "start": [0, 0], "end": [10, 10], "speed": 0.1})
SIM_06 = ("sim.odrive_firmware='0.6'", "sim.watchdog_timeout_s=0")  # the device watchdog starts disabled
SAME_MEANING = {0x00, 0x02, 0x07, 0x0B, 0x0C, 0x0D, 0x0E, 0x0F, 0x11, 0x12, 0x13, 0x18, 0x1A, 0x1B}
HOST_TO_DRIVE = SAME_MEANING | {0x03, 0x04, 0x06, 0x16, 0x19}  # 0x03 only as a request (empty)
WATCHDOG_BIT, DRV_FAULT = 0x0100_0000, 0x20


@pytest.fixture
def sim06() -> Iterator[int]:
    with sim_hub_process(HUB_YAML, *SIM_06) as port:
        yield port


@pytest.fixture
def observer(sim06: int) -> Iterator[Observer]:
    obs = Observer(sim06)
    try:
        yield obs
    finally:
        obs.close()


def daemon_args(port: int, *sets: str) -> list[str]:
    args = ["run", "--config", HUB_YAML, "--no-telemetry", "--set", f"bus.port={port}", "--trajectory", DIAGONAL]
    for s in sets:
        args += ["--set", s]
    return args


def is_moving(f: Frame) -> bool:
    return f.cmd == 0x0D and abs(struct.unpack_from("<f", f.data)[0]) > 0.05


def is_version_reply(node: int):  # type: ignore[no-untyped-def]
    return lambda f: f.node == node and f.cmd == 0x00 and len(f.data) == 8


def from_daemon(f: Frame) -> bool:
    """A frame the daemon sent (requests are empty; device replies and cyclic frames are not)."""
    return f.cmd in HOST_TO_DRIVE and not (f.cmd in (0x00, 0x03) and f.data)


def test_the_daemon_detects_0_6_over_the_hub_sends_nothing_version_dependent_before_and_tracks(
    sim06: int, observer: Observer
) -> None:
    daemon = start(daemon_args(sim06))
    try:
        assert observer.wait_for(is_moving, 20.0) is not None, "the daemon never drove the wheels"
        frames = list(observer.frames)
        for node in (0, 1):
            reply = next(f for f in frames if is_version_reply(node)(f))
            assert bytes(reply.data) == bytes([2, 5, 2, 0, 0, 6, 10, 0])
            before = [f for f in frames if f.node == node and from_daemon(f) and f.t_s < reply.t_s]
            assert before and {f.cmd for f in before} <= SAME_MEANING
            assert all(f.data == b"\x00" for f in before if f.cmd == 0x18)  # Clear_Errors, identify 0
        rc, out = stop(daemon)
        assert rc == 0, out
        for wheel, node in (("right", 0), ("left", 1)):
            assert f"{wheel}: node {node}: ODrive S1 (hardware 5.2.0), firmware 0.6.10 (detected" in out
    finally:
        stop(daemon)


def test_a_drv_fault_over_the_hub_is_named_and_the_daemon_keeps_running(sim06: int, observer: Observer) -> None:
    daemon = start(daemon_args(sim06))
    try:
        assert observer.wait_for(is_moving, 20.0) is not None
        t_fault = time.monotonic()
        fault_command("127.0.0.1", sim06, "fault error left")
        request = observer.wait_for(lambda f: f.t_s >= t_fault and f.node == 1 and f.cmd == 0x03 and not f.data, 5.0)
        assert request is not None, "no Get_Error request after the error heartbeat"
        answer = observer.wait_for(lambda f: f.t_s >= t_fault and f.node == 1 and f.cmd == 0x03 and f.data, 5.0)
        assert answer is not None and struct.unpack("<II", answer.data) == (DRV_FAULT, DRV_FAULT)
        time.sleep(0.3)
        assert daemon.poll() is None
        rc, out = stop(daemon)
        assert rc == 0, out
        assert "left drive: error 0x00000020 (DRV_FAULT, procedure result DISARMED)" in out
    finally:
        stop(daemon)


def test_the_drive_watchdog_is_set_up_over_rx_sdo_and_trips_when_the_axis_hears_nothing(
    sim06: int, observer: Observer, tmp_path: Path
) -> None:
    path = tmp_path / "flat_endpoints.json"
    path.write_text(json.dumps(flat_endpoints_document("s1", (0, 6, 10))))
    daemon = start(daemon_args(sim06, "drives.left.watchdog_timeout_s=0.2", f"drives.left.flat_endpoints={path}"))
    try:
        assert observer.wait_for(is_moving, 20.0) is not None
        frames = list(observer.frames)
        writes = [f for f in frames if f.node == 1 and f.cmd == 0x04 and f.data[0] == 1]
        reads = [f for f in frames if f.node == 1 and f.cmd == 0x04 and f.data[0] == 0]
        answers = [f for f in frames if f.node == 1 and f.cmd == 0x05]
        assert len(writes) == 2 and len(reads) == 2 and len(answers) == 2
        assert writes[0].data[4:] == struct.pack("<f", 0.2) and writes[1].data[4:] == b"\x01"
        assert all(w.t_s < r.t_s for w in writes for r in reads)
        t_deaf = time.monotonic()
        fault_command("127.0.0.1", sim06, "fault deaf left")
        tripped = observer.wait_for(lambda f: f.t_s >= t_deaf and f.node == 1 and f.cmd == 0x01
                                    and struct.unpack_from("<I", f.data)[0] & WATCHDOG_BIT, 5.0)
        assert tripped is not None, "the drive's watchdog did not expire"
        assert tripped.t_s - t_deaf >= 0.15  # 0.2 s timeout, minus the hub's jitter
        time.sleep(0.3)
        rc, out = stop(daemon)
        assert rc == 0, out
        assert "CAN watchdog enabled on the drive with a 0.2 s timeout (read back)" in out
        assert "left drive: error 0x01000000 (WATCHDOG_TIMER_EXPIRED" in out
    finally:
        stop(daemon)
