"""ODrive 0.6 endpoint access: a build's flat_endpoints.json, and the CAN watchdog set up through RxSdo.

flat_endpoints.json (exported from each firmware build; ODrive's can_param_access.py reads it)::

    {"fw_version": "0.6.10", "hw_version": "5.2.0",
     "endpoints": {"axis0.config.watchdog_timeout": {"id": 123, "type": "float"}, ...}}

Endpoint ids move between builds, so the file must be the one of the drive's firmware and
hardware version as Get_Version reports them; `FlatEndpoints.version_mismatch` says when not.

`WatchdogSetup` writes axis0.config.watchdog_timeout [s] and then axis0.config.enable_watchdog,
waits `settle_s` (0.6.11+ confirms each write with a TxSdo, which must not pass for the answer
to a read: there is no sequence number), then reads both back and compares. Pure: it returns the
frames to send and takes the TxSdo payloads it is handed.
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final, Literal

import can

from drivers.odrive.codec06 import VersionInfo, encode_rx_sdo_read, encode_rx_sdo_write

__all__ = ["ENABLE_WATCHDOG", "FORMATS", "WATCHDOG_TIMEOUT", "Endpoint", "FlatEndpoints", "WatchdogSetup"]

FORMATS: Final[dict[str, str]] = {
    "bool": "?", "uint8": "B", "int8": "b", "uint16": "H", "int16": "h",
    "uint32": "I", "int32": "i", "uint64": "Q", "int64": "q", "float": "f",
}
"""flat_endpoints.json type -> struct code (ODrive's can_param_access.py)."""

WATCHDOG_TIMEOUT: Final = "axis0.config.watchdog_timeout"
ENABLE_WATCHDOG: Final = "axis0.config.enable_watchdog"


@dataclass(frozen=True, slots=True)
class Endpoint:
    path: str
    id: int
    type: str

    @property
    def fmt(self) -> str:
        return FORMATS[self.type]


@dataclass(frozen=True, slots=True)
class FlatEndpoints:
    """The endpoints of one firmware build (source: where they were read from)."""

    source: str
    fw_version: str
    hw_version: str
    endpoints: Mapping[str, Endpoint]

    @classmethod
    def load(cls, path: str | Path) -> FlatEndpoints:
        """Read a flat_endpoints.json; ValueError naming the file and what is wrong with it."""
        try:
            doc = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"{path}: cannot read flat_endpoints.json: {exc}") from None
        return cls.from_document(doc, str(path))

    @classmethod
    def from_document(cls, doc: Any, source: str) -> FlatEndpoints:
        """The endpoints of a parsed flat_endpoints.json; ValueError naming `source` when malformed."""
        if not isinstance(doc, dict) or not isinstance(doc.get("endpoints"), dict):
            raise ValueError(f"{source}: expected an object with \"endpoints\", \"fw_version\" and \"hw_version\"")
        fw, hw = doc.get("fw_version"), doc.get("hw_version")
        if not isinstance(fw, str) or not isinstance(hw, str):
            raise ValueError(f"{source}: fw_version and hw_version must be strings such as \"0.6.10\", \"5.2.0\"")
        endpoints: dict[str, Endpoint] = {}
        for name, entry in doc["endpoints"].items():
            if isinstance(entry, dict) and isinstance(entry.get("id"), int) and isinstance(entry.get("type"), str):
                endpoints[name] = Endpoint(name, entry["id"], entry["type"])
        return cls(source, fw, hw, endpoints)

    def endpoint(self, path: str, *types: str) -> Endpoint:
        """The endpoint at `path`, of one of `types`; ValueError naming the file when missing or mistyped."""
        found = self.endpoints.get(path)
        if found is None:
            raise ValueError(f"{self.source}: no endpoint {path!r}")
        if found.type not in types or not 0 <= found.id <= 0xFFFF:
            raise ValueError(f"{self.source}: endpoint {path!r} is {found.type} id {found.id}, expected "
                             f"{' or '.join(types)} with a 16-bit id")
        return found

    def version_mismatch(self, version: VersionInfo) -> str | None:
        """Why this file does not fit the drive that reported `version`, or None when it does."""
        fw = self.fw_version.partition("-")[0]  # "0.6.10-dev" is built from 0.6.10
        if (fw, self.hw_version) == (version.fw_version, version.hw_version):
            return None
        return (f"{self.source} is for firmware {self.fw_version} on hardware {self.hw_version}, but the drive "
                f"reports firmware {version.fw_version} on hardware {version.hw_version} ({version.product}); "
                "endpoint ids differ between builds: use the drive's own flat_endpoints.json")


SetupState = Literal["idle", "settling", "reading", "done", "failed"]


class WatchdogSetup:
    """Enable one 0.6 axis' CAN watchdog with timeout_s [s] through RxSdo, and verify it by reading back."""

    def __init__(self, node_id: int, endpoints: FlatEndpoints, timeout_s: float, *,
                 settle_s: float = 0.1, reply_timeout_s: float = 0.5) -> None:
        if not (math.isfinite(timeout_s) and timeout_s > 0.0):
            raise ValueError(f"watchdog timeout must be > 0 s, got {timeout_s!r}")
        self.node_id = node_id
        self.endpoints = endpoints
        self.timeout_s = timeout_s
        self.settle_s = settle_s
        self.reply_timeout_s = reply_timeout_s
        self._timeout_ep = endpoints.endpoint(WATCHDOG_TIMEOUT, "float")
        self._enable_ep = endpoints.endpoint(ENABLE_WATCHDOG, "bool")
        # What a read must return, as the bytes the value is packed into.
        self._expected = {
            self._timeout_ep.id: struct.pack("<f", timeout_s),
            self._enable_ep.id: struct.pack("<?", True),
        }
        self.state: SetupState = "idle"
        self.failure: str | None = None
        self._since_s = 0.0
        self._confirmed: set[int] = set()
        self.tx_sdo_frames = 0

    @property
    def done(self) -> bool:
        return self.state == "done"

    def start(self, now_s: float, version: VersionInfo | None) -> list[can.Message]:
        """The two writes to send now, or [] with `failure` set when the file does not fit the drive."""
        self._confirmed.clear()
        if version is None:
            return self._fail("the drive did not report its firmware and hardware version (Get_Version), so "
                              f"{self.endpoints.source} cannot be checked against it")
        mismatch = self.endpoints.version_mismatch(version)
        if mismatch is not None:
            return self._fail(mismatch)
        self.state, self._since_s, self.failure = "settling", now_s, None
        return [
            encode_rx_sdo_write(self.node_id, self._timeout_ep.id, "f", self.timeout_s),
            encode_rx_sdo_write(self.node_id, self._enable_ep.id, "?", True),
        ]

    def step(self, now_s: float) -> list[can.Message]:
        """The reads once the writes have settled; `failure` when the answers do not come in time."""
        if self.state == "settling" and now_s - self._since_s >= self.settle_s - 1e-9:
            self.state, self._since_s = "reading", now_s
            return [encode_rx_sdo_read(self.node_id, ep_id) for ep_id in self._expected]
        if self.state == "reading" and now_s - self._since_s > self.reply_timeout_s:
            missing = [WATCHDOG_TIMEOUT if i == self._timeout_ep.id else ENABLE_WATCHDOG
                       for i in self._expected if i not in self._confirmed]
            self._fail(f"no TxSdo answer within {self.reply_timeout_s:.2f} s to reading {', '.join(missing)}")
        return []

    def on_tx_sdo(self, endpoint_id: int, value: bytes, now_s: float) -> None:
        """Take one TxSdo (endpoint id, value bytes); before the reads it is a write confirmation, ignored."""
        self.tx_sdo_frames += 1
        expected = self._expected.get(endpoint_id)
        if self.state != "reading" or expected is None:
            return
        if value[: len(expected)] != expected:
            path = WATCHDOG_TIMEOUT if endpoint_id == self._timeout_ep.id else ENABLE_WATCHDOG
            self._fail(f"{path} (endpoint {endpoint_id}) reads back {value[: len(expected)].hex()} after writing "
                       f"{expected.hex()}: the drive did not take the watchdog settings")
            return
        self._confirmed.add(endpoint_id)
        if self._confirmed == set(self._expected):
            self.state = "done"

    def _fail(self, why: str) -> list[can.Message]:
        self.state, self.failure = "failed", why
        return []
