"""A frozen subscriber (SIGSTOPped process) must not block the publisher nor the control loop.

The TelemetryServer and a fake 100 Hz loop run in this process; a subscriber to everything
(`wmr/freeze/**`) runs in a child that is stopped with SIGSTOP. To make a blocking put show up
within the test's time, a second child puts 64 KiB blobs (DROP) on `wmr/freeze/bulk` while the
subscriber is frozen: this process routes them to the frozen child, which fills the transmission
queue toward it within milliseconds (64 KiB socket buffers on that link; the load runs in
another process so that it does not compete for this process's GIL). Measured here with the
publishers switched to BLOCK: the publisher got out 73 of ~150 samples in the frozen phase against
~130 in the free phase (puts stalled up to 0.2 s each); with DROP, 124..144 against 122..148.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from wmr_drive.telemetry.server import TelemetryServer
from wmr_drive.telemetry.session import DAEMON_DEFAULTS, close_session, open_session

sys.path.insert(0, str(Path(__file__).resolve().parent))
import telemetry_helpers as th

PREFIX = "wmr/freeze"
RATE_HZ = 100.0  # telemetry at the loop rate: the most puts per second the daemon allows itself
PHASE_S = 1.5


def _phase(daemon: th.FakeDaemon, server: TelemetryServer) -> tuple[int, float, float]:
    """(samples published, loop lateness p99 s, loop lateness max s) over one phase."""
    published0 = server.counters()["telemetry_published"]
    start = len(daemon.lateness_s)
    time.sleep(PHASE_S)
    lateness = np.array(daemon.lateness_s[start:])
    return (server.counters()["telemetry_published"] - published0,
            float(np.percentile(lateness, 99)), float(lateness.max()))


@pytest.mark.parametrize("on_loop", [False, True], ids=["publisher-thread", "control-thread"])
def test_a_frozen_subscriber_blocks_neither_the_publisher_nor_the_control_loop(on_loop: bool) -> None:
    # on_loop: the daemon offers sample_call and the loop thread itself publishes (the real daemon).
    port = th.free_port()
    # With on_loop, the daemon's own session defaults (a put waits at most 100 µs for a full queue).
    session = open_session({**th.peer_mapping(port), "transport/link/tcp/so_sndbuf": th.SMALL_BUF}, None,
                           defaults=DAEMON_DEFAULTS if on_loop else None)
    daemon = (th.LoopCallingFakeDaemon() if on_loop else th.FakeDaemon()).start()
    server = TelemetryServer(daemon, session, PREFIX, RATE_HZ, 2.0, on_control_thread=on_loop)
    child = th.spawn("subscribe", "--port", str(port), "--key", f"{PREFIX}/**")
    loader = None
    try:
        server.start()
        # With sample_call no publisher thread exists: the loop thread does the puts.
        assert any(t.name == "telemetry-pub" for t in threading.enumerate()) is not on_loop
        th.wait_ready(child)
        time.sleep(0.3)  # the child's subscription reaches this peer
        free = _phase(daemon, server)

        os.kill(child.pid, signal.SIGSTOP)
        loader = th.spawn("blast", "--port", str(port), "--key", f"{PREFIX}/bulk")
        th.wait_ready(loader)
        frozen = _phase(daemon, server)
        put_max_s = server.put_max_s()
    finally:
        if loader is not None:
            th.stop_process(loader)
        # A resumed child wades through its backlog before it sees SIGTERM (>5 s): it is a
        # throwaway reader, so it is killed outright.
        th.stop_process(child, signal.SIGKILL)
        server.stop()
        daemon.close()
        close_session(session)

    print(f"free: published {free[0]}, loop lateness p99 {free[1] * 1e3:.2f} ms max {free[2] * 1e3:.2f} ms")
    print(f"frozen: published {frozen[0]}, loop lateness p99 {frozen[1] * 1e3:.2f} ms max {frozen[2] * 1e3:.2f} ms")
    print(f"longest single put {put_max_s * 1e3:.2f} ms")
    # 1.5 s at 100 Hz = 150 samples per phase. The free phase is this run's own baseline (the
    # machine's load hits both phases alike): a publisher stalled by the frozen subscriber gets out
    # about half of it (measured with BLOCK), one that is not gets out about as many.
    assert frozen[0] >= 0.8 * free[0], (free, frozen)
    # Sanity bounds only: a put blocked until the link gives up lasts up to 5 s (wait_before_close).
    assert put_max_s < 1.0, put_max_s
    # The loop thread never touches the network: its worst lateness stays far below a stall.
    assert frozen[2] < 1.0, frozen
