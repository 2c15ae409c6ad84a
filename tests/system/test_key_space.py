"""telemetry.schema.KEY_SPACE (the docs' Zenoh reference) is exactly what TelemetryServer declares.

The server runs against a recording stand-in for the Zenoh session, with localization on (the
fix subscriber and odom_raw exist only then) and off.
"""

from __future__ import annotations

from typing import Any

import pytest

from tests.system.telemetry_helpers import FakeDaemon, FakeLocalizationDaemon
from wmr_drive.telemetry.schema import KEY_SPACE
from wmr_drive.telemetry.server import TelemetryServer

PREFIX = "wmr/keys"


class _Declared:
    def put(self, *args: Any, **kwargs: Any) -> None: ...

    def undeclare(self) -> None: ...


class _RecordingSession:
    """What TelemetryServer.start declares, as (kind, key): put, queryable, subscriber, token."""

    def __init__(self) -> None:
        self.declared: set[tuple[str, str]] = set()

    def declare_publisher(self, key: str, **kwargs: Any) -> _Declared:
        self.declared.add(("put", key))
        return _Declared()

    def declare_queryable(self, key: str, *args: Any, **kwargs: Any) -> _Declared:
        self.declared.add(("queryable", key))
        return _Declared()

    def declare_subscriber(self, key: str, *args: Any, **kwargs: Any) -> _Declared:
        self.declared.add(("subscriber", key))
        return _Declared()

    def liveliness(self) -> _RecordingSession:
        return self

    def declare_token(self, key: str) -> _Declared:
        self.declared.add(("token", key))
        return _Declared()


@pytest.mark.parametrize("localization", [False, True])
def test_the_key_space_is_what_the_server_declares(localization: bool) -> None:
    daemon = (FakeLocalizationDaemon() if localization else FakeDaemon()).start()
    session = _RecordingSession()
    server = TelemetryServer(daemon, session, PREFIX, 50.0, 2.0)  # type: ignore[arg-type]
    try:
        server.start()
    finally:
        server.stop()
        daemon.close()
    only_with_localization = {"odom_raw", "fix"}  # cmd/calibration is always served (an error without)
    expected = {(k.kind, f"{PREFIX}/{k.suffix}") for k in KEY_SPACE
                if localization or k.suffix not in only_with_localization}
    assert session.declared == expected
