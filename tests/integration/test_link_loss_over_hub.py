"""`wmr-drive run` against `wmr-drive sim` over the socketcand hub, with the hub gone for 2 s.

The hub drops every client and refuses connections for 2 s (`< wmrsim drop 2 >`, the path of
a socketcand gateway restarting or a USB adapter unplugged), then listens again on the same
port. The daemon faults naming the link, stays alive and does not spin while the link is gone
(its CPU over the outage, compared with its own CPU while tracking just before, in the same run:
a spinning reconnect or loop costs a whole core, a ratio this machine's load cannot fake; the
share of a core is printed, and `wmr-drive bench` is where CPU figures are measured), reconnects
within 3 s of the hub's return, sends nothing but zero until a reset, and after the reset a
trajectory drives.
Commands and status travel over Zenoh as a client would send them.
"""

from __future__ import annotations

import json
import os
import socket
import struct
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from sim_bus.hub import fault_command
from tests.integration.hub_helpers import REPO, Observer, free_port, sim_hub_process, stop, wait_exit
from tests.integration.test_run_over_hub import CMD_SET_INPUT_VEL, DIAGONAL, HUB_YAML, is_moving_command

DROP_S = 2.0
# The outage's CPU may be at most this fraction of the tracking daemon's: without the link the
# daemon does less (no frames in or out), so even a noisy machine keeps it well below 1.
MAX_LOST_TO_TRACKING_CPU = 0.9
# A backstop whatever the tracking share: a spinning thread alone is 100 % of a core.
MAX_LOST_CPU_SHARE = 0.25


def cpu_s(pid: int) -> float:
    """CPU time of every live thread of the process so far [s] (/proc/<pid>/task/*/schedstat: in
    ns, where /proc/<pid>/stat counts 10 ms ticks, 0.6 % of a core over this test's windows).
    A thread that ends inside a window drops out of it: the rebuild attempts' short threads;
    one that spins does not end."""
    total_ns = 0
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            with open(f"/proc/{pid}/task/{tid}/schedstat", encoding="ascii") as fh:
                total_ns += int(fh.read().split()[0])
        except (FileNotFoundError, ProcessLookupError):  # the thread ended between list and read
            continue
    return total_ns * 1e-9


def cpu_share(pid: int, seconds: float) -> float:
    """The process's CPU over the next `seconds` of wall time, as a fraction of one core."""
    cpu0, wall0 = cpu_s(pid), time.monotonic()
    time.sleep(seconds)
    return (cpu_s(pid) - cpu0) / (time.monotonic() - wall0)


def wait_until(predicate: Callable[[], bool], timeout_s: float, step_s: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step_s)
    return predicate()


def listening(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.2):
            return True
    except OSError:
        return False


class Zenoh:
    """A Zenoh client of the daemon: its latest status, and command queries."""

    def __init__(self, port: int) -> None:
        from wmr_drive.telemetry.session import client_mapping, open_session

        self.session: Any = open_session(client_mapping(f"tcp/127.0.0.1:{port}"), None)
        self.status: dict[str, Any] = {}
        self._sub = self.session.declare_subscriber("wmr/sim1/status", self._on_status)

    def _on_status(self, sample: Any) -> None:
        self.status = json.loads(sample.payload.to_bytes())

    def command(self, name: str, payload: dict[str, Any] | None = None) -> dict[str, Any]:
        body = json.dumps(payload).encode() if payload is not None else None
        for reply in self.session.get(f"wmr/sim1/cmd/{name}", payload=body, timeout=5.0):
            if reply.ok is not None:
                return dict(json.loads(reply.ok.payload.to_bytes()))
        return {"ok": False, "error": "no reply"}

    def close(self) -> None:
        from wmr_drive.telemetry.session import close_session

        self._sub.undeclare()
        close_session(self.session)


@pytest.fixture
def hub() -> Iterator[int]:
    with sim_hub_process(HUB_YAML) as port:
        yield port


def test_the_hub_gone_for_2_s_faults_idles_reconnects_and_re_arms_only_on_reset(hub: int) -> None:
    zenoh_port = free_port()
    args = ["run", "--config", HUB_YAML, "--set", f"bus.port={hub}", "--trajectory", DIAGONAL,
            "--set", f'telemetry.zenoh={{mode: peer, listen/endpoints: ["tcp/127.0.0.1:{zenoh_port}"], '
                     "scouting/multicast/enabled: false}", "--set", "telemetry.status_rate_hz=5"]
    env = {k: v for k, v in os.environ.items() if not k.startswith("WMR_DRIVE_TEST_")}
    env["PYTHONUNBUFFERED"] = "1"
    daemon = subprocess.Popen([sys.executable, "-m", "wmr_drive.cli", *args], stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True, env=env, cwd=REPO)
    observer = Observer(hub)
    client: Zenoh | None = None
    try:
        if observer.wait_for(is_moving_command, 20.0) is None:
            pytest.fail(f"the daemon never drove the wheels: {stop(daemon)}")
        client = Zenoh(zenoh_port)
        assert wait_until(lambda: client.status.get("link") == "connected", 5.0), client.status
        window_s = DROP_S - 0.6  # the outage's window below: 0.3 s after the fault to 0.1 s before the end
        tracking_share = cpu_share(daemon.pid, window_s)
        assert client.status["state"] == "TRACKING", client.status

        t_drop = time.monotonic()
        assert fault_command("127.0.0.1", hub, f"drop {DROP_S}") == "ok"
        observer.close()
        assert wait_until(lambda: client.status.get("state") == "FAULT", 1.0), client.status
        fault = client.status["fault"]
        assert fault.startswith(f"link CAN socketcand can0@127.0.0.1:{hub} lost: "), fault
        assert client.status["link"] in ("lost", "reconnecting")
        # The daemon while the link is gone: alive, cycling, publishing, not spinning.
        time.sleep(0.3)
        lost_share = cpu_share(daemon.pid, t_drop + DROP_S - 0.1 - time.monotonic())
        assert daemon.poll() is None
        seen = (f"CPU {lost_share:.1%} of a core while the link was lost, {tracking_share:.1%} while "
                f"tracking just before ({lost_share / tracking_share:.2f} of it)")
        print(f"\n{seen}")
        assert lost_share < MAX_LOST_TO_TRACKING_CPU * tracking_share, seen
        assert lost_share < MAX_LOST_CPU_SHARE, seen
        assert client.status["state"] == "FAULT" and client.status["link"] in ("lost", "reconnecting")

        assert wait_until(lambda: listening(hub), 3.0), "the hub did not come back"
        t_back = time.monotonic()
        observer = Observer(hub)
        assert wait_until(lambda: client.status.get("link") == "connected", 3.5), client.status["links"]
        assert observer.wait_for(lambda f: f.cmd == CMD_SET_INPUT_VEL, 1.0) is not None
        first = min(f.t_s for f in observer.frames if f.cmd == CMD_SET_INPUT_VEL)
        print(f"reconnected {first - t_back:.2f} s after the hub came back")
        assert first - t_back < 3.0, f"reconnected {first - t_back:.2f} s after the hub came back"
        time.sleep(0.5)
        assert client.status["state"] == "FAULT"
        before_reset = [f for f in list(observer.frames) if f.cmd == CMD_SET_INPUT_VEL]
        assert before_reset and all(struct.unpack_from("<f", f.data)[0] == 0.0 for f in before_reset), \
            "a non-zero setpoint before reset"

        assert client.command("reset") == {"ok": True, "state": "IDLE"}
        t_reset = time.monotonic()
        reply = client.command("trajectory", {"kind": "line", "start": [0, 0], "end": [10, 0], "speed": 0.2})
        assert reply["ok"], reply
        assert observer.wait_for(lambda f: f.t_s > t_reset and is_moving_command(f), 5.0) is not None
        assert client.status["links"][0]["losses"] >= 1 and client.status["links"][0]["reconnects"] >= 1
        rc, out = stop(daemon)
        assert rc == 0, out
        assert "link connected again" in out
    finally:
        if client is not None:
            client.close()
        observer.close()
        if daemon.poll() is None:
            wait_exit(daemon, 0.1)
