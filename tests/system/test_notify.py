"""sd_notify against a fake service manager: a unix datagram socket we bind ourselves."""

from __future__ import annotations

import os
import shutil
import socket
import tempfile
import threading
import time
import uuid
from collections.abc import Iterator

import pytest

from wmr_drive.runtime.notify import Notifier, WatchdogFeeder, counter_advanced


class FakeManager:
    """The receiving end of $NOTIFY_SOCKET; `address` is the value to put in the variable."""

    def __init__(self, sock: socket.socket, address: str) -> None:
        self.sock = sock
        self.address = address

    def receive(self, timeout_s: float = 2.0) -> bytes:
        self.sock.settimeout(timeout_s)
        return self.sock.recv(4096)

    def drain(self) -> list[bytes]:
        """Every datagram queued so far, without waiting."""
        self.sock.setblocking(False)
        messages: list[bytes] = []
        while True:
            try:
                messages.append(self.sock.recv(4096))
            except BlockingIOError:
                return messages


@pytest.fixture
def path_manager() -> Iterator[FakeManager]:
    # A short directory of our own: sun_path holds at most 107 bytes, pytest's tmp_path can be longer.
    directory = tempfile.mkdtemp(prefix="wmr-notify-")
    path = os.path.join(directory, "notify.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    try:
        yield FakeManager(sock, path)
    finally:
        sock.close()
        shutil.rmtree(directory)


@pytest.fixture
def abstract_manager() -> Iterator[FakeManager]:
    name = f"wmr-notify-test-{uuid.uuid4().hex}"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(b"\0" + name.encode())
    try:
        yield FakeManager(sock, "@" + name)
    finally:
        sock.close()


@pytest.mark.parametrize("manager_fixture", ["path_manager", "abstract_manager"])
def test_each_call_delivers_exactly_its_message(manager_fixture: str, request: pytest.FixtureRequest) -> None:
    manager: FakeManager = request.getfixturevalue(manager_fixture)
    with Notifier(env={"NOTIFY_SOCKET": manager.address}) as notifier:
        assert notifier.enabled
        assert notifier.ready()
        assert manager.receive() == b"READY=1"
        assert notifier.status("TRACKING line 42%")
        assert manager.receive() == b"STATUS=TRACKING line 42%"
        assert notifier.watchdog()
        assert manager.receive() == b"WATCHDOG=1"
        assert notifier.stopping()
        assert manager.receive() == b"STOPPING=1"
        assert (notifier.sent, notifier.send_failures) == (4, 0)


def test_status_text_is_kept_on_one_line(path_manager: FakeManager) -> None:
    # A newline would start a second KEY= assignment in the datagram.
    with Notifier(env={"NOTIFY_SOCKET": path_manager.address}) as notifier:
        notifier.status("FAULT\nfeedback lost")
    assert path_manager.receive() == b"STATUS=FAULT feedback lost"


def test_default_environment_is_os_environ(path_manager: FakeManager, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("NOTIFY_SOCKET", path_manager.address)
    with Notifier() as notifier:
        notifier.ready()
    assert path_manager.receive() == b"READY=1"


def test_without_notify_socket_every_call_is_a_silent_no_op() -> None:
    notifier = Notifier(env={"WATCHDOG_USEC": "100000"})
    assert not notifier.enabled
    assert notifier.watchdog_interval_s is None  # nobody to ping
    assert [notifier.ready(), notifier.status("x"), notifier.watchdog(), notifier.stopping()] == [False] * 4
    assert (notifier.sent, notifier.send_failures) == (0, 0)
    assert WatchdogFeeder(notifier, lambda: True).start() is False


def test_a_send_to_a_vanished_manager_is_counted_not_raised() -> None:
    directory = tempfile.mkdtemp(prefix="wmr-notify-")
    try:
        notifier = Notifier(env={"NOTIFY_SOCKET": os.path.join(directory, "gone.sock")})
        assert notifier.enabled
        assert notifier.ready() is False
        assert notifier.watchdog() is False
        assert (notifier.sent, notifier.send_failures) == (0, 2)
        assert notifier.last_error is not None
        notifier.close()
    finally:
        shutil.rmtree(directory)


@pytest.mark.parametrize(
    ("watchdog_pid", "expected_interval_s"),
    [
        (None, 0.05),  # WATCHDOG_USEC=100000 µs = 0.1 s; ping at half of it: 0.05 s
        ("self", 0.05),
        ("other", None),  # inherited from the parent: not our watchdog
        ("junk", None),
    ],
)
def test_watchdog_interval_is_half_of_watchdog_usec_for_our_pid_only(
    path_manager: FakeManager, watchdog_pid: str | None, expected_interval_s: float | None
) -> None:
    env = {"NOTIFY_SOCKET": path_manager.address, "WATCHDOG_USEC": "100000"}
    pids = {"self": str(os.getpid()), "other": str(os.getpid() + 1), "junk": "12x"}
    if watchdog_pid is not None:
        env["WATCHDOG_PID"] = pids[watchdog_pid]
    with Notifier(env=env) as notifier:
        assert notifier.watchdog_interval_s == expected_interval_s


def test_no_watchdog_usec_means_no_watchdog_interval(path_manager: FakeManager) -> None:
    with Notifier(env={"NOTIFY_SOCKET": path_manager.address}) as notifier:
        assert notifier.watchdog_interval_s is None
        assert WatchdogFeeder(notifier, lambda: True).start() is False


def test_feeder_pings_at_half_the_watchdog_period_while_healthy(path_manager: FakeManager) -> None:
    env = {"NOTIFY_SOCKET": path_manager.address, "WATCHDOG_USEC": "100000"}
    with Notifier(env=env) as notifier:
        feeder = WatchdogFeeder(notifier, lambda: True)
        started_s = time.monotonic()
        assert feeder.start()
        time.sleep(0.5)
        feeder.stop()
        elapsed_s = time.monotonic() - started_s
        assert not feeder.running
    messages = path_manager.drain()
    assert set(messages) == {b"WATCHDOG=1"}
    # One ping per 0.05 s interval, the first after one interval: 0.5 s / 0.05 s = 10. Pings
    # cannot come early, so elapsed/0.05 bounds them above; a loaded machine may lose some.
    assert 3 <= len(messages) <= elapsed_s / 0.05 + 1
    assert feeder.pings_sent == len(messages)


def test_feeder_sends_nothing_while_the_loop_is_unhealthy(path_manager: FakeManager) -> None:
    env = {"NOTIFY_SOCKET": path_manager.address, "WATCHDOG_USEC": "100000"}
    asked = threading.Event()

    def unhealthy() -> bool:
        asked.set()
        return False

    with Notifier(env=env) as notifier, WatchdogFeeder(notifier, unhealthy) as feeder:
        assert asked.wait(5.0)
        time.sleep(0.3)  # about six more intervals of 0.05 s, all withheld
    assert path_manager.drain() == []
    assert feeder.pings_withheld >= 1
    assert feeder.pings_sent == 0


def test_feeder_treats_a_raising_health_check_as_unhealthy(path_manager: FakeManager) -> None:
    asked = threading.Event()

    def broken() -> bool:
        asked.set()
        raise RuntimeError("loop state unreadable")

    with Notifier(env={"NOTIFY_SOCKET": path_manager.address}) as notifier:
        feeder = WatchdogFeeder(notifier, broken, interval_s=0.02)
        assert feeder.start()
        assert asked.wait(5.0)
        time.sleep(0.05)
        assert feeder.running  # the exception did not kill the thread
        feeder.stop()
    assert path_manager.drain() == []


def test_feeder_resumes_pinging_when_the_loop_recovers(path_manager: FakeManager) -> None:
    healthy = threading.Event()
    with (
        Notifier(env={"NOTIFY_SOCKET": path_manager.address}) as notifier,
        WatchdogFeeder(notifier, healthy.is_set, interval_s=0.02),
    ):
        time.sleep(0.1)
        assert path_manager.drain() == []
        healthy.set()
        assert path_manager.receive(timeout_s=5.0) == b"WATCHDOG=1"


def test_counter_advanced_is_true_only_after_the_counter_moved() -> None:
    cycles = [0]
    is_healthy = counter_advanced(lambda: cycles[0])
    assert is_healthy() is False  # still 0, as at creation
    cycles[0] = 3
    assert is_healthy() is True  # 0 -> 3
    assert is_healthy() is False  # 3 -> 3: the loop is stuck
    cycles[0] = 4
    assert is_healthy() is True

