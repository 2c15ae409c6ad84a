"""Which firmware an ODrive axis runs (0.5.x or 0.6.x): heartbeat layout plus a Get_Version probe. Pure.

The procedure of docs/drives.md §3 (a synthesis; ODrive documents none):
- Heartbeat layout: 0.5.3-0.5.6 set byte 7 bit 7 (trajectory_done, true by default; bit 0 is
  the controller error flag) with bytes 5 and 6 flags of 0 or 1; 0.6.x leaves byte 7 at 0, has
  byte 6 = 0 or 1 (trajectory_done) and byte 5 = a procedure result (0..16). A byte 7 of 0 is
  also what 0.5.2 (state as u32) or a 0.5 axis running a trajectory sends, so a 0.6 layout
  alone proves nothing: it needs the Get_Version reply.
- Get_Version (id node << 5 | 0x000, RTR or empty): 0.6 answers with 8 bytes, 0.5 ignores it.
- Both must agree; a disagreement, or a 0.6 layout without a reply, fails (fail closed).
  A 0.5 layout without a reply within `probe_timeout_s` (one heartbeat period) is 0.5: that
  keeps the arming time 0.5 axes always had, and a reply delayed beyond it (a congested bus)
  still fails, when it comes. A 0.6 layout is probed again every REPROBE_S for up to
  `reply_timeout_s` before it fails.
- Node 0's Get_Version id is 0x000, CANopen's NMT id: node 0 is never probed on a bus where
  CANopen traffic was seen, and only after listening `canopen_listen_s` for such traffic. A
  0.5 layout on node 0 is taken on its own (0.6 never sets byte 7).

`FirmwareDetector` holds the state; the axis feeds it frames and the time, and sends the probe
when `step` says so. It never touches a bus or a clock.
"""

from __future__ import annotations

from typing import Final, Literal

from drivers.odrive.codec06 import MAX_PROCEDURE_RESULT, VersionInfo
from drivers.odrive.frames import Firmware

__all__ = ["DEFAULT_CANOPEN_LISTEN_S", "DEFAULT_PROBE_TIMEOUT_S", "DEFAULT_REPLY_TIMEOUT_S", "FirmwareDetector",
           "Layout", "heartbeat_layout"]

Layout = Literal["0.5", "0.6", "neither"]

DEFAULT_PROBE_TIMEOUT_S: Final = 0.1  # 0.5 layout: no answer this long is 0.5 (a 0.6 answers within 1 ms)
DEFAULT_REPLY_TIMEOUT_S: Final = 1.0  # 0.6 layout: keep asking this long before failing (bus or TCP delays)
REPROBE_S: Final = 0.25  # 0.6 layout: ask again this often while waiting
DEFAULT_CANOPEN_LISTEN_S: Final = 0.5  # listen this long for CANopen heartbeats before probing node 0


def heartbeat_layout(data: bytes | bytearray) -> Layout:
    """Which firmware's layout an 8-byte heartbeat payload has (bytes 5-7); "neither" if none fits."""
    if len(data) != 8:
        return "neither"
    b5, b6, b7 = data[5], data[6], data[7]
    if b7 in (0x80, 0x81) and b5 <= 1 and b6 <= 1:
        return "0.5"
    if b7 == 0 and b6 <= 1 and b5 <= MAX_PROCEDURE_RESULT:
        return "0.6"
    return "neither"


def _tail(data: bytes) -> str:
    return " ".join(f"{b:02X}" for b in data[5:8])


class FirmwareDetector:
    """The firmware of one axis, decided from its heartbeats and a Get_Version probe.

    expected: None to detect; "0.6" when set by hand (only the version is read, where allowed);
    "0.5" when set by hand (nothing is sent). Times are the caller's [s].
    After `start`, `firmware` (or `failure`) is set as soon as the evidence allows.
    """

    def __init__(self, node_id: int, *, expected: Firmware | None = None,
                 probe_timeout_s: float = DEFAULT_PROBE_TIMEOUT_S,
                 reply_timeout_s: float = DEFAULT_REPLY_TIMEOUT_S,
                 canopen_listen_s: float = DEFAULT_CANOPEN_LISTEN_S) -> None:
        self.node_id = node_id
        self.expected = expected
        self.probe_timeout_s = probe_timeout_s
        self.reply_timeout_s = reply_timeout_s
        self.canopen_listen_s = canopen_listen_s
        self.firmware: Firmware | None = expected
        self.version: VersionInfo | None = None
        self.failure: str | None = None
        self.evidence = "configured" if expected is not None else ""
        self._layout: Layout | None = None
        self._last_heartbeat = b""
        self._started_s: float | None = None
        self._probe_sent_s: float | None = None  # the first probe of this attempt
        self._last_probe_s = 0.0
        self.probes = 0
        self._version_done = expected != "0.6"  # no version to wait for

    # --- what the axis hears -------------------------------------------------------------
    def on_heartbeat(self, data: bytes | bytearray, now_s: float) -> None:
        """Take one heartbeat payload (also before `start`: the layout does not depend on it)."""
        self._last_heartbeat = bytes(data)
        self._layout = heartbeat_layout(data)

    def on_version(self, version: VersionInfo, now_s: float) -> None:
        """Take a Get_Version reply (8 bytes); after a 0.5 decision it is a (late) disagreement."""
        self.version = version
        self._version_done = True
        if self.expected is None and self.firmware == "0.5" and self.failure is None:
            self.firmware = None
            self._fail(f"the node answered Get_Version with {version.describe()} after it was taken for 0.5 "
                       f"(0.5 heartbeat layout, no answer within {self.probe_timeout_s:.2f} s)")

    # --- progress ------------------------------------------------------------------------
    @property
    def done(self) -> bool:
        """The firmware is known (or detection failed), and no version reply is awaited."""
        return self.failure is not None or (self.firmware is not None and self._version_done)

    @property
    def started(self) -> bool:
        return self._started_s is not None

    def start(self, now_s: float) -> None:
        """Begin (again, after a failure): a new probe may be sent; the heartbeats seen so far count."""
        if self.started and self.failure is None:
            return  # under way or done: the firmware does not change between arming attempts
        if self.expected is None:
            self.firmware = None
        self.failure = None
        self._started_s = now_s
        self._probe_sent_s = None
        self.probes = 0

    def step(self, now_s: float, canopen_seen: str | None = None) -> bool:
        """Advance to now_s; True when the caller must send the Get_Version request now.

        canopen_seen: a description of CANopen traffic seen on the bus, or None.
        """
        if self._started_s is None or self.done:
            return False
        if self.expected == "0.6":
            return self._step_version_only(now_s, canopen_seen)
        layout = self._layout
        if layout == "neither":
            return self._fail(f"the heartbeat (bytes 5-7 = {_tail(self._last_heartbeat)}) matches neither the 0.5 "
                              "nor the 0.6 layout")
        if self.version is not None:
            return self._on_reply(layout)
        if layout == "0.5" and self.node_id == 0:
            return self._decide("0.5", "0.5 heartbeat layout; node 0 is not probed: its Get_Version id 0x000 "
                                "is CANopen NMT")
        if self._probe_sent_s is None:
            return self._probe_if_allowed(now_s, canopen_seen, layout)
        waited_s = now_s - self._probe_sent_s
        if layout == "0.5" and waited_s >= self.probe_timeout_s - 1e-9:
            return self._decide("0.5", f"0.5 heartbeat layout, no Get_Version reply within "
                                f"{self.probe_timeout_s:.2f} s")
        if layout != "0.6":
            return False  # no heartbeat yet
        if waited_s >= self.reply_timeout_s - 1e-9:
            return self._fail(f"the heartbeat looks like firmware 0.6 (bytes 5-7 = {_tail(self._last_heartbeat)}) "
                              f"but no Get_Version reply came within {self.reply_timeout_s:.2f} s ({self.probes} "
                              "requests; 0.6 firmware older than 0.6.9 may not answer; 0.5.2 also sends this layout)")
        if now_s - self._last_probe_s >= REPROBE_S - 1e-9:
            return self._probe_if_allowed(now_s, canopen_seen, layout)
        return False

    def _on_reply(self, layout: Layout | None) -> bool:
        version = self.version
        assert version is not None
        if (version.fw_major, version.fw_minor) != (0, 6):
            return self._fail(f"the node answered Get_Version with {version.describe()}: only 0.5.x and 0.6.x "
                              "are supported")
        if layout is None:
            return False  # wait for a heartbeat to cross-check
        if layout == "0.5":
            return self._fail(f"the heartbeat looks like firmware 0.5 (bytes 5-7 = {_tail(self._last_heartbeat)}) "
                              f"but the node answered Get_Version with {version.describe()}")
        return self._decide("0.6", "Get_Version reply and 0.6 heartbeat layout")

    def _probe_if_allowed(self, now_s: float, canopen_seen: str | None, layout: Layout | None) -> bool:
        if self.node_id != 0:
            return self._probe(now_s)
        if canopen_seen is not None:
            what = "its heartbeat looks like firmware 0.6" if layout == "0.6" else "its firmware is unknown"
            return self._fail(f"node 0 cannot be probed: {what}, and Get_Version for node 0 goes out on id 0x000, "
                              f"the CANopen NMT id, on a bus with CANopen traffic ({canopen_seen})")
        assert self._started_s is not None
        if now_s - self._started_s < self.canopen_listen_s - 1e-9 or layout is None:
            return False
        return self._probe(now_s)

    def _probe(self, now_s: float) -> bool:
        if self._probe_sent_s is None:
            self._probe_sent_s = now_s
        self._last_probe_s = now_s
        self.probes += 1
        return True

    def _step_version_only(self, now_s: float, canopen_seen: str | None) -> bool:
        """Firmware 0.6 set by hand: read the version once, where allowed; give up after the timeout."""
        if self._probe_sent_s is None:
            if self.node_id == 0 and canopen_seen is not None:
                self._version_done = True  # never probe 0x000 on a CANopen bus; the version stays unknown
                self.evidence = f"configured; version not read: CANopen traffic on the bus ({canopen_seen})"
                return False
            assert self._started_s is not None
            if self.node_id == 0 and now_s - self._started_s < self.canopen_listen_s - 1e-9:
                return False
            return self._probe(now_s)
        if now_s - self._probe_sent_s >= self.reply_timeout_s - 1e-9:
            self._version_done = True
            self.evidence = f"configured; no Get_Version reply within {self.reply_timeout_s:.2f} s"
        elif now_s - self._last_probe_s >= REPROBE_S - 1e-9 and not (self.node_id == 0 and canopen_seen):
            return self._probe(now_s)
        return False

    def _decide(self, firmware: Firmware, evidence: str) -> bool:
        self.firmware = firmware
        self.evidence = f"detected: {evidence}"
        self._version_done = True
        return False

    def _fail(self, why: str) -> bool:
        self.failure = why
        return False

    def describe(self) -> str:
        """What is known, for the status and the start-up log, e.g. "ODrive S1 (hardware 5.2.0), firmware 0.6.10"."""
        if self.failure is not None:
            return f"firmware unknown: {self.failure}"
        if self.firmware is None:
            return "detecting the firmware" if self.started else "firmware not known yet"
        if self.version is not None and self.firmware == "0.6":
            return f"{self.version.describe()} ({self.evidence})"
        return f"ODrive firmware {self.firmware}.x ({self.evidence})"
