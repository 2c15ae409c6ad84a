"""config/zenoh-acl.json5 with real sessions in separate processes: viewer reads, operator commands,
a fix source puts pose fixes and nothing else.

The server child loads the shipped ACL config (only its listen port is changed); the clients are
the CLI tools, run as children with the shipped client configs (only the endpoint is changed).
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import telemetry_helpers as th

from wmr_drive.telemetry.session import close_session, open_session

CONFIG = th.REPO / "config"
ACL = CONFIG / "zenoh-acl.json5"
VIEWER = CONFIG / "zenoh-viewer.json5"
OPERATOR = CONFIG / "zenoh-operator.json5"
FIX_SOURCE = CONFIG / "zenoh-fix-source.json5"
FIX = json.dumps({"x_m": 1.0, "y_m": 2.0, "std_xy_m": 0.01, "source": "mocap"}).encode()


@pytest.fixture(scope="module")
def port() -> Iterator[int]:
    with th.server("--zenoh-config", str(ACL), "--status-rate-hz", "5", "--localization",
                   prefix="wmr/guarded") as (_, p):
        yield p


def cli(port: int, module: str, client_config: Path | None, *args: str) -> tuple[int, str]:
    conn = ["--connect", th.endpoint(port)]
    if client_config is not None:
        conn += ["--zenoh-config", str(client_config)]
    done = th.run_cli(module, *conn, *args)
    return done.returncode, done.stdout


def test_the_viewer_sees_the_robot_and_its_telemetry(port: int) -> None:
    code, out = cli(port, "monitor", VIEWER, "--once", "--json", "--timeout", "3")
    assert code == 0, out
    robots = {r["id"]: r for r in json.loads(out)["robots"]}
    assert robots["guarded"]["alive"] is True
    assert robots["guarded"]["pose"]["seq"] > 0
    assert robots["guarded"]["status"]["state"] == "IDLE"


def test_the_viewers_command_gets_no_reply_and_never_reaches_the_daemon(port: int) -> None:
    code, out = cli(port, "send", VIEWER, "--timeout", "1", "guarded", "estop")
    assert code == 3, out  # send's "no reply" exit: the query was denied
    assert json.loads(out)["ok"] is False
    code, _ = cli(port, "send", VIEWER, "guarded", "cmd_vel", "0.5", "0.0")  # a put: denied silently
    assert code == 0
    # The operator may read the config; the daemon saw no estop and no cmd_vel from the viewer.
    code, out = cli(port, "monitor", OPERATOR, "--once", "--json", "--robot", "guarded")
    status = json.loads(out)["robots"][0]["status"]
    assert status["state"] == "IDLE"
    assert "calls_estop" not in status["counters"] and "calls_cmd_vel" not in status["counters"]


def test_the_operators_command_is_carried_out(port: int) -> None:
    code, out = cli(port, "send", OPERATOR, "guarded", "stop")
    assert code == 0, out
    assert json.loads(out) == {"ok": True, "state": "IDLE"}


def test_a_client_without_credentials_cannot_connect(port: int) -> None:
    code, _ = cli(port, "monitor", None, "--once", "--json", "--timeout", "1")
    assert code == 4  # monitor's "cannot connect" exit


def _counters(port: int) -> dict[str, int]:
    code, out = cli(port, "monitor", OPERATOR, "--once", "--json", "--robot", "guarded")
    assert code == 0, out
    return dict(json.loads(out)["robots"][0]["status"]["counters"])


def _put_fixes(port: int, client_config: Path, n: int) -> None:
    """n fixes on wmr/guarded/fix from a session with these credentials, once it sees the subscriber."""
    session = open_session(None, str(client_config), {"connect/endpoints": [th.endpoint(port)]})
    try:
        publisher = session.declare_publisher("wmr/guarded/fix")
        deadline = time.monotonic() + 5.0
        while not publisher.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.05)  # the fix source learns of the daemon's subscriber (egress declare_subscriber)
        for _ in range(n):
            publisher.put(FIX)
        time.sleep(0.5)  # let the puts reach the daemon before the session closes
        publisher.undeclare()
    finally:
        close_session(session)


def test_the_fix_source_may_put_fixes_but_not_commands_or_cmd_vel(port: int) -> None:
    before = _counters(port)
    _put_fixes(port, FIX_SOURCE, 3)
    code, out = cli(port, "send", FIX_SOURCE, "--timeout", "1", "guarded", "estop")
    assert code == 3, out  # no reply: the query was denied
    code, _ = cli(port, "send", FIX_SOURCE, "guarded", "cmd_vel", "0.5", "0.0")  # a put: denied silently
    assert code == 0
    after = _counters(port)
    assert after.get("calls_fix", 0) - before.get("calls_fix", 0) == 3
    assert after["fixes_received"] - before["fixes_received"] == 3
    assert "calls_estop" not in after and "calls_cmd_vel" not in after
    code, out = cli(port, "monitor", FIX_SOURCE, "--once", "--json", "--timeout", "2")
    assert code == 1 and json.loads(out)["robots"] == []  # no telemetry: it does not even see the robot


def test_the_viewer_may_not_put_fixes(port: int) -> None:
    before = _counters(port)
    _put_fixes(port, VIEWER, 2)
    assert _counters(port).get("calls_fix", 0) == before.get("calls_fix", 0)
