"""The scan's CAN edge: listen, then read-only requests, on one python-can bus (I/O).

1. Listen `listen_s` and classify (`census`).
2. SDO upload sweep of 0x1000 over CANopen nodes 1-127 (minus the ids an ODrive heard reads as a
   command), then, per node that answered or was heard, 0x1018:1-4 and 0x1008 with canopen's SDO
   client (segmented upload for long names). An abort answer also proves a CANopen node.
3. Get_Version (remote frame) to each ODrive heard, where `plan` allows it given every CANopen node
   found (the quiet ones too: hence after the sweep); wait for the answers.
4. Get_Bus_Voltage_Current (remote frame) to each ODrive, where allowed.
Every frame sent goes through `ScanNetwork.send_message` (also into the frame log, with is_rx False);
nothing here configures, arms or changes the NMT state of anything.
"""

from __future__ import annotations

import math
import struct
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Final

import can
import canopen
from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError

from drivers.odrive.bus_watch import canopen_frame
from drivers.odrive.codec05 import CODEC_05
from drivers.odrive.codec06 import CODEC_06, decode_version
from drivers.odrive.detect import heartbeat_layout
from wmr_drive.tools.scan import plan
from wmr_drive.tools.scan.canopen_identity import CanopenIdentity, identity_from_uploads
from wmr_drive.tools.scan.census import Census, ListenResult
from wmr_drive.tools.scan.report import OdriveFound

SDO_UPLOAD_1000: Final = b"\x40\x00\x10\x00\x00\x00\x00\x00"  # initiate upload of 0x1000:00
_SDO_ANSWERS: Final = frozenset({0x42, 0x43, 0x47, 0x4B, 0x4F, 0x41, 0x80})  # upload responses and abort
DEFAULT_ANSWER_WAIT_S: Final = 0.3  # give the answers this long on a loaded bus [s]
SEND_RETRY_S: Final = 0.5  # keep retrying a frame the interface refused (transmit queue full) this long [s]


class ScanBusError(Exception):
    """The bus cannot be opened or written (exit 3), naming it."""


@dataclass
class CanScanResult:
    listen: ListenResult
    odrives: list[OdriveFound] = field(default_factory=list)
    canopen: list[CanopenIdentity] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    voltage_asked: set[int] = field(default_factory=set)  # ODrive nodes sent Get_Bus_Voltage_Current
    sent: list[can.Message] = field(default_factory=list)


class FrameRecorder(can.Listener):
    """Every frame received, and the frame log (both directions), behind one lock."""

    def __init__(self, frame_log: can.Listener | None) -> None:
        self.lock = threading.Lock()
        self.frames: list[can.Message] = []
        self.frame_log = frame_log

    def on_message_received(self, msg: can.Message) -> None:
        with self.lock:
            self.frames.append(msg)
            if self.frame_log is not None:
                self.frame_log.on_message_received(msg)

    def log_sent(self, msg: can.Message) -> None:
        with self.lock:
            if self.frame_log is not None:
                self.frame_log.on_message_received(msg)

    def since(self, start: int) -> list[can.Message]:
        with self.lock:
            return self.frames[start:]


class ScanNetwork(canopen.Network):
    """canopen's Network with every frame sent recorded (the SDO client sends through here too)."""

    def __init__(self, bus: can.BusABC, recorder: FrameRecorder) -> None:
        super().__init__(bus)
        self.recorder = recorder
        self.sent: list[can.Message] = []

    def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
        """Send one frame; a full transmit queue (SocketCAN's ENOBUFS with the default txqueuelen of 10,
        during the 127-frame sweep) is waited out for up to SEND_RETRY_S before it counts as a failure."""
        deadline = time.monotonic() + SEND_RETRY_S
        while True:
            try:
                super().send_message(can_id, data, remote)
                break
            except can.CanError as exc:
                if time.monotonic() >= deadline:
                    raise ScanBusError(f"sending on 0x{can_id:03X} failed: {exc}") from exc
                time.sleep(0.002)
        msg = can.Message(timestamp=time.time(), arbitration_id=can_id, data=bytes(data), is_remote_frame=remote,
                          is_extended_id=can_id > 0x7FF, is_rx=False)
        self.sent.append(msg)
        self.recorder.log_sent(msg)


def open_bus(bus_kwargs: Mapping[str, Any], source: str) -> can.BusABC:
    try:
        return can.Bus(**dict(bus_kwargs))
    except (can.CanError, OSError, ValueError, TypeError, ImportError) as exc:
        raise ScanBusError(f"{source}: cannot open CAN bus {dict(bus_kwargs)}: {exc}") from None


def _wait(recorder: FrameRecorder, start: int, done: Callable[[list[can.Message]], bool], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not done(recorder.since(start)):
        time.sleep(0.005)


def _std(msgs: list[can.Message]) -> list[can.Message]:
    return [m for m in msgs if not m.is_extended_id and not m.is_remote_frame and not m.is_error_frame]


def scan_can(bus_kwargs: Mapping[str, Any], *, source: str = "bus", listen_s: float = 1.0,
             answer_wait_s: float = DEFAULT_ANSWER_WAIT_S, frame_log: can.Listener | None = None) -> CanScanResult:
    """Scan one bus; ScanBusError when it cannot be opened or written."""
    bus = open_bus(bus_kwargs, source)
    recorder = FrameRecorder(frame_log)
    network = ScanNetwork(bus, recorder)
    listeners: list[can.Listener] = [*network.listeners, recorder]  # canopen's dispatcher, then ours
    network.notifier = can.Notifier(bus, listeners, 0.05)
    try:
        return _scan(network, recorder, listen_s, answer_wait_s)
    finally:
        network.notifier.stop(1.0)
        network.notifier = None
        bus.shutdown()


def _scan(network: ScanNetwork, recorder: FrameRecorder, listen_s: float, answer_wait_s: float) -> CanScanResult:
    t0 = time.monotonic()
    time.sleep(listen_s)
    census = Census(heartbeat_layout, canopen_frame)
    for m in recorder.since(0):
        census.observe(m.arbitration_id, bytes(m.data), is_remote=m.is_remote_frame, is_extended=m.is_extended_id)
    heard = census.result()
    result = CanScanResult(heard)
    layouts = {n: h.layout for n, h in heard.odrives.items()}
    # CANopen first: the ODrive requests below must know every CANopen node, the quiet ones too
    answered = _sweep(network, recorder, set(layouts), answer_wait_s, result)
    reads = plan.identity_reads(answered, heard.canopen, layouts)  # a heartbeat is CANopen enough, too
    result.skipped += [f"identity of CANopen node {d.node_id}: {d.skip_reason}" for d in reads if not d.send]
    result.canopen = [_identity(network, d.node_id, heard, d.send) for d in reads]
    canopen_nodes = [d.node_id for d in reads]
    versions = _ask_versions(network, recorder, layouts, canopen_nodes, heard, time.monotonic() - t0,
                             answer_wait_s, result)
    volts = _ask_bus_voltages(network, recorder, list(layouts), canopen_nodes, answer_wait_s, result)
    result.odrives = [_odrive(heard, n, versions.get(n), volts.get(n)) for n in sorted(layouts)]
    result.sent = list(network.sent)
    return result


def _ask_versions(network: ScanNetwork, recorder: FrameRecorder, layouts: dict[int, str], canopen_nodes: list[int],
                  heard: ListenResult, listened_s: float, wait_s: float, result: CanScanResult) -> dict[int, bytes]:
    decisions = plan.version_requests(layouts, canopen_nodes, listened_s, heard.canopen_seen())
    result.skipped += [f"Get_Version to ODrive node {d.node_id}: {d.skip_reason}" for d in decisions if not d.send]
    ids = {d.can_id: d.node_id for d in decisions if d.send}
    return _remote_requests(network, recorder, ids, wait_s)


def _remote_requests(network: ScanNetwork, recorder: FrameRecorder, ids: dict[int, int],
                     wait_s: float) -> dict[int, bytes]:
    """Send a remote frame on each id; {node: the 8-byte answer on that id}."""
    if not ids:
        return {}
    start = len(recorder.since(0))
    for can_id in ids:
        network.send_message(can_id, b"", remote=True)

    def answers(msgs: list[can.Message]) -> dict[int, bytes]:
        return {ids[m.arbitration_id]: bytes(m.data) for m in _std(msgs) if m.arbitration_id in ids and m.dlc == 8}

    _wait(recorder, start, lambda msgs: len(answers(msgs)) == len(ids), wait_s)
    return answers(recorder.since(start))


def _sweep(network: ScanNetwork, recorder: FrameRecorder, odrive_nodes: set[int], wait_s: float,
           result: CanScanResult) -> list[int]:
    decisions = plan.sdo_sweep(odrive_nodes)
    skipped = [d for d in decisions if not d.send]
    if skipped:
        result.skipped.append(f"SDO upload to CANopen nodes {[d.node_id for d in skipped]}: {skipped[0].skip_reason}"
                              + (" (and the like)" if len(skipped) > 1 else ""))
    start = len(recorder.since(0))
    wanted = plan.sdo_answer_nodes(decisions, odrive_nodes)
    for d in decisions:
        if d.send:
            network.send_message(d.can_id, SDO_UPLOAD_1000)

    def found(msgs: list[can.Message]) -> set[int]:
        return {wanted[m.arbitration_id] for m in _std(msgs) if m.arbitration_id in wanted and m.dlc == 8
                and m.data[0] in _SDO_ANSWERS and bytes(m.data[1:4]) == b"\x00\x10\x00"}

    _wait(recorder, start, lambda msgs: False, wait_s)  # the answers of all nodes: wait the whole time
    return sorted(found(recorder.since(start)))


def _upload(node: canopen.RemoteNode, index: int, subindex: int) -> bytes | None:
    try:
        return bytes(node.sdo.upload(index, subindex))
    except (SdoAbortedError, SdoCommunicationError):
        return None


def _identity(network: ScanNetwork, node_id: int, heard: ListenResult, read: bool) -> CanopenIdentity:
    """The node's identity by SDO upload (canopen's client: expedited or segmented), or only what was heard."""
    state = heard.canopen[node_id].nmt_state if node_id in heard.canopen else None
    if not read:
        return identity_from_uploads(node_id, {}, state)
    node = network.add_node(node_id, canopen.ObjectDictionary())  # type: ignore[no-untyped-call]
    uploads: dict[tuple[int, int], bytes | None] = {(0x1000, 0): _upload(node, 0x1000, 0)}
    for sub in (1, 2, 3, 4):
        uploads[(0x1018, sub)] = _upload(node, 0x1018, sub)
    uploads[(0x1008, 0)] = _upload(node, 0x1008, 0)
    return identity_from_uploads(node_id, uploads, state)


def _ask_bus_voltages(network: ScanNetwork, recorder: FrameRecorder, odrive_nodes: list[int], canopen_nodes: list[int],
                      wait_s: float, result: CanScanResult) -> dict[int, float]:
    decisions = plan.bus_voltage_requests(odrive_nodes, canopen_nodes)
    result.skipped += [f"Get_Bus_Voltage_Current to ODrive node {d.node_id}: {d.skip_reason}"
                       for d in decisions if not d.send]
    result.voltage_asked = {d.node_id for d in decisions if d.send}
    answers = _remote_requests(network, recorder, {d.can_id: d.node_id for d in decisions if d.send}, wait_s)
    volts = {node: float(struct.unpack_from("<f", data)[0]) for node, data in answers.items()}
    return {node: round(v, 3) for node, v in volts.items() if math.isfinite(v)}  # float32: to the millivolt


def _odrive(heard: ListenResult, node: int, version: bytes | None, bus_voltage_v: float | None) -> OdriveFound:
    h = heard.odrives[node]
    codec = CODEC_06 if h.layout == "0.6" else CODEC_05
    beat = codec.decode_heartbeat(h.heartbeat)
    fw, hw = None, None
    if version is not None:
        info = decode_version(version)
        fw, hw = info.fw_version, info.product.removeprefix("ODrive ")
    return OdriveFound(node_id=node, layout=h.layout, firmware_version=fw, hardware=hw,
                       axis_state=codec.state_name(beat.axis_state), error=beat.axis_error, bus_voltage_v=bus_voltage_v)
