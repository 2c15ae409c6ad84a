"""Every way `wmr-drive run` ends, while it tracks: zero and IDLE on both axes within 0.2 s, then exit.

The daemon runs as a process against `wmr-drive sim` (one hub process for the module) over the
socketcand hub, and a third client watches the bus (tests/integration/hub_helpers.py). Stop
signals (TERM, INT, HUP, QUIT) exit 0; a crash injected into a thread of the daemon (test hook:
WMR_DRIVE_TEST_HOOKS=1, WMR_DRIVE_TEST_CRASH_THREAD=NAME, SIGUSR2) exits 4 with the traceback
logged, timed from the moment the exception was raised in that thread; a console whose reader
went away does not end or fail the daemon. The RoboClaw's serial I/O thread, which only exists
with a serial port, is crashed in this process against the emulated RoboClaw on a pty.
"""

from __future__ import annotations

import json
import os
import re
import signal
import struct
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from tests.integration.hub_helpers import (
    REPO,
    Frame,
    Observer,
    free_port,
    sim_hub_process,
    stop,
    wait_exit,
)
from tests.integration.test_run_over_hub import (
    CMD_SET_INPUT_VEL,
    DIAGONAL,
    HUB_YAML,
    host_frames,
    is_idle_request,
    is_moving_command,
)

STOP_S = 0.2  # safety.stop_timeout_s: zero and IDLE on both axes within this of the request
CRASH_STAMP = re.compile(r"injected crash \(test hook\) at monotonic ([\d.]+) s")


@pytest.fixture(scope="module")
def hub() -> Iterator[int]:
    with sim_hub_process(HUB_YAML) as port:
        yield port


@pytest.fixture
def observer(hub: int) -> Iterator[Observer]:
    obs = Observer(hub)
    try:
        yield obs
    finally:
        obs.close()


def spawn(hub: int, *, crash_thread: str | None = None, zenoh_port: int | None = None,
          stdout: int = subprocess.PIPE, stderr: int = subprocess.STDOUT) -> subprocess.Popen[str]:
    args = ["run", "--config", HUB_YAML, "--set", f"bus.port={hub}", "--trajectory", DIAGONAL]
    if zenoh_port is None:
        args.append("--no-telemetry")
    else:
        args += ["--set", f'telemetry.zenoh={{mode: peer, listen/endpoints: ["tcp/127.0.0.1:{zenoh_port}"], '
                          "scouting/multicast/enabled: false}"]
    env = {k: v for k, v in os.environ.items() if not k.startswith("WMR_DRIVE_TEST_")}
    env["PYTHONUNBUFFERED"] = "1"
    if crash_thread is not None:
        env.update(WMR_DRIVE_TEST_HOOKS="1", WMR_DRIVE_TEST_CRASH_THREAD=crash_thread)
    return subprocess.Popen([sys.executable, "-m", "wmr_drive.cli", *args], stdout=stdout, stderr=stderr,
                            text=True, env=env, cwd=REPO)


def wait_tracking(observer: Observer, daemon: subprocess.Popen[str]) -> None:
    assert observer.wait_for(is_moving_command, 20.0) is not None, "the daemon never drove the wheels"
    time.sleep(0.3)  # tracking for a while: the stop must bring moving wheels to rest
    assert daemon.poll() is None


def assert_zero_then_idle_within(observer: Observer, since_s: float, limit_s: float) -> None:
    """On both axes, after `since_s` [monotonic s]: an IDLE request within limit_s, right after a
    zero velocity, and no motion commanded from then on."""
    def idle_after(node: int) -> Callable[[Frame], bool]:
        return lambda f: f.t_s >= since_s and bool(is_idle_request(node)(f))

    idle = [observer.wait_for(idle_after(n), 5.0) for n in (0, 1)]
    assert all(f is not None for f in idle), "no IDLE request on both axes"
    latest_s = max(f.t_s for f in idle if f is not None) - since_s
    assert latest_s < limit_s, f"IDLE on both axes {latest_s * 1e3:.0f} ms after the request"
    time.sleep(0.1)  # frames a late cycle might still send
    after = host_frames(observer, since_s=since_s)
    for node, idle_frame in zip((0, 1), idle, strict=True):
        mine: list[Frame] = [f for f in after if f.node == node]
        i = mine.index(idle_frame)  # type: ignore[arg-type]
        assert mine[i - 1].cmd == CMD_SET_INPUT_VEL and struct.unpack_from("<f", mine[i - 1].data)[0] == 0.0
        assert not any(is_moving_command(f) for f in mine[i:]), f"axis {node} commanded to move after IDLE"


# ------------------------------------------------------------------------------------ signals
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP, signal.SIGQUIT],
                         ids=lambda s: s.name)
def test_each_stop_signal_while_tracking_ends_in_zero_and_idle_within_0_2_s_and_exit_0(
    hub: int, observer: Observer, sig: signal.Signals
) -> None:
    daemon = spawn(hub)
    try:
        wait_tracking(observer, daemon)
        t_signal = time.monotonic()
        daemon.send_signal(sig)
        assert_zero_then_idle_within(observer, t_signal, STOP_S)
        rc, out = wait_exit(daemon, 10.0)
        assert rc == 0, out
        assert f"{sig.name}: stopping" in out and "stopped: zero velocity sent and both drives disabled" in out
    finally:
        stop(daemon)


def test_a_second_signal_neither_cuts_the_safe_stop_short_nor_changes_the_exit_code(
    hub: int, observer: Observer
) -> None:
    daemon = spawn(hub)
    try:
        wait_tracking(observer, daemon)
        t_signal = time.monotonic()
        daemon.send_signal(signal.SIGINT)
        time.sleep(0.02)  # a second signal sent before the first is delivered would merge with it
        daemon.send_signal(signal.SIGINT)  # the impatient second Ctrl-C: during the stop or the teardown
        assert_zero_then_idle_within(observer, t_signal, STOP_S)
        rc, out = wait_exit(daemon, 10.0)
        assert rc == 0, out  # not a KeyboardInterrupt (130) nor a kill by SIGINT (-2)
    finally:
        stop(daemon)


# ------------------------------------------------------------------------------------ crashes
def query_config(zenoh_port: int) -> None:
    """One command query (wakes a command worker); the daemon may not answer: it is crashing."""
    from wmr_drive.telemetry.session import client_mapping, close_session, open_session

    session = open_session(client_mapping(f"tcp/127.0.0.1:{zenoh_port}"), None)
    try:
        for _ in session.get("wmr/sim1/cmd/config", timeout=2.0):
            pass
    finally:
        close_session(session)


@pytest.mark.parametrize("thread", ["MainThread", "wmr-control", "telemetry-pub", "telemetry-status", "wmr-cmd"])
def test_a_crash_of_each_daemon_thread_ends_in_zero_and_idle_within_0_2_s_and_exit_4(
    hub: int, observer: Observer, thread: str
) -> None:
    zenoh_port = free_port() if thread.startswith(("telemetry", "wmr-cmd")) else None
    daemon = spawn(hub, crash_thread=thread, zenoh_port=zenoh_port)
    try:
        wait_tracking(observer, daemon)
        t_signal = time.monotonic()
        daemon.send_signal(signal.SIGUSR2)
        if thread == "wmr-cmd":
            query_config(zenoh_port)  # type: ignore[arg-type]  # the workers wait for a query
        rc, out = wait_exit(daemon, 15.0)
        assert rc == 4, out
        m = CRASH_STAMP.search(out)
        assert m is not None, out
        t_crash = float(m.group(1))
        assert t_signal <= t_crash < t_signal + 3.0, out
        assert_zero_then_idle_within(observer, t_crash, STOP_S)
        assert re.search(rf"unhandled exception in thread {thread}\S*\nTraceback", out), out
        assert re.search(rf"stopped after an unhandled InjectedCrash in thread {thread}\S*: zero velocity sent "
                         r"and both drives disabled; exit 4", out), out
    finally:
        stop(daemon)


# ------------------------------------------------------------------------------------ console
def test_a_closed_stdout_and_stderr_neither_end_nor_fail_the_daemon(hub: int, observer: Observer) -> None:
    daemon = spawn(hub, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        wait_tracking(observer, daemon)
        assert daemon.stdout is not None and daemon.stderr is not None
        daemon.stdout.close()
        daemon.stderr.close()  # the reader is gone: every console write now fails with EPIPE
        time.sleep(1.5)  # at least one console status line (one per second) meets the closed pipe
        assert daemon.poll() is None, "the daemon ended when its console went away"
        t_moving = time.monotonic()
        assert observer.wait_for(lambda f: f.t_s > t_moving and is_moving_command(f), 2.0) is not None, \
            "the daemon stopped driving when its console went away"
        t_signal = time.monotonic()
        daemon.send_signal(signal.SIGTERM)
        assert_zero_then_idle_within(observer, t_signal, STOP_S)
        assert daemon.wait(10.0) == 0
    finally:
        if daemon.poll() is None:
            daemon.kill()
            daemon.wait()


# ------------------------------------------------------------------------------------ RoboClaw I/O
def test_a_crash_of_the_roboclaw_io_thread_still_sends_zero_within_0_2_s(tmp_path: Path) -> None:
    from sim_bus.roboclaw import PtyRoboclawServer, RoboclawSimRobot
    from wmr_drive.backends.roboclaw import sim_params_from
    from wmr_drive.cli.app import Daemon
    from wmr_drive.config import load
    from wmr_drive.core.state_machine_types import StartTrajectory
    from wmr_drive.runtime.process import InjectedCrash, ProcessGuard, inject_crash
    from wmr_drive.runtime.runners import RealtimeRunner

    link = str(tmp_path / "ttyRoboclaw")
    # The controller's own serial timeout (2 s here) would stop it too, much later: the zero
    # within 0.2 s can only come from the daemon.
    cfg = load(REPO / "config" / "sim-roboclaw.yaml", [
        f"drives.right.port={link}", f"drives.left.port={link}", "safety.feedback_timeout_s=0.25",
        "drives.right.serial_timeout_s=2.0", "drives.left.serial_timeout_s=2.0"])
    switch_interval_s = sys.getswitchinterval()
    sys.setswitchinterval(0.001)
    server = PtyRoboclawServer(RoboclawSimRobot(sim_params_from(cfg)), link, baudrate=115200).start()
    robot = server.robot
    try:
        daemon = Daemon(cfg)
        try:
            core = daemon.core
            core.submit(StartTrajectory(core.validate_trajectory(json.loads(DIAGONAL))))
            runner = RealtimeRunner(core)
            with ProcessGuard() as guard:
                guard.on_stop(core.request_shutdown)
                runner.start()
                deadline_s = time.monotonic() + 5.0
                while robot.wheel_command_counts_s("right") == 0 and time.monotonic() < deadline_s:
                    time.sleep(0.01)
                assert robot.wheel_command_counts_s("right") != 0, core.status()
                t_inject = time.monotonic()
                hit = inject_crash(f"roboclaw {link}")  # the driver's thread, not the emulator's
                assert len(hit) == 1 and hit[0].endswith("-io"), hit
                assert core.stopped.wait(2.0)
                while (robot.wheel_command_counts_s("right"), robot.wheel_command_counts_s("left")) != (0, 0):
                    assert time.monotonic() - t_inject < STOP_S, "the RoboClaw was not sent zero in time"
                    time.sleep(0.002)
                assert runner.join(2.0)
            assert isinstance(guard.crash, InjectedCrash) and (guard.crash_thread or "").endswith("-io")
            assert runner.error is None  # the control thread itself carried on to the stop
        finally:
            daemon.close()
    finally:
        server.stop()
        sys.setswitchinterval(switch_interval_s)
    assert server.error is None
