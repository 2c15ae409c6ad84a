"""The RoboClaw configs and backend wiring: files load, ports are grouped, failures name the key."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest

from drivers.roboclaw import RoboclawMotor, RoboclawPort
from wmr_drive.backends import backend_for
from wmr_drive.backends.roboclaw import RoboclawBackend
from wmr_drive.config import ConfigError, RoboclawDriveConfig, load

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name", ["roboclaw-serial.yaml", "sim-roboclaw.yaml"])
def test_the_roboclaw_configs_load_with_one_controller_for_both_wheels(name: str) -> None:
    cfg = load(REPO / "config" / name)
    right, left = cfg.drives.right, cfg.drives.left
    assert isinstance(right, RoboclawDriveConfig) and isinstance(left, RoboclawDriveConfig)
    assert (right.port, right.address, right.channel) == (left.port, left.address, "M1")
    assert left.channel == "M2" and (right.direction, left.direction) == (1, -1)
    assert isinstance(backend_for(cfg), RoboclawBackend)


def test_an_absent_serial_port_is_a_config_error_naming_the_key(tmp_path: Path) -> None:
    missing = tmp_path / "ttyNothing"
    cfg = load(REPO / "config" / "roboclaw-serial.yaml",
               [f"drives.right.port={missing}", f"drives.left.port={missing}"])
    with pytest.raises(ConfigError, match=r"drives\.right\.port: cannot open"):
        RoboclawBackend(cfg).build_hardware()


def test_lockstep_hardware_shares_one_synchronous_port_for_both_wheels() -> None:
    cfg = load(REPO / "config" / "sim-roboclaw.yaml")
    with RoboclawBackend(cfg).lockstep_sim() as sim:
        hw = RoboclawBackend(cfg).build_hardware(sim_link=sim.link)
        try:
            assert len(hw.ports) == 1 and isinstance(hw.ports[0], RoboclawPort) and not hw.ports[0].threaded
            assert isinstance(hw.right, RoboclawMotor) and hw.right.channel == "M1"
        finally:
            hw.close()


def test_run_does_not_embed_a_simulator_when_the_drives_use_the_sims_link(tmp_path: Path) -> None:
    link = str(tmp_path / "rc")
    cfg = load(REPO / "config" / "sim-roboclaw.yaml",
               [f"sim.pty_link={link}", f"drives.right.port={link}", f"drives.left.port={link}"])
    with RoboclawBackend(cfg).embedded_sim() as embedded:
        assert embedded is None  # `wmr-drive sim` serves at that path


def test_wmr_drive_sim_serves_at_the_pty_link_and_the_daemon_side_reaches_it(tmp_path: Path,
                                                                            capsys: pytest.CaptureFixture[str]) -> None:
    link = str(tmp_path / "rc")
    cfg = load(REPO / "config" / "sim-roboclaw.yaml",
               [f"sim.pty_link={link}", f"drives.right.port={link}", f"drives.left.port={link}"])
    stop = threading.Event()
    result: list[int] = []
    server = threading.Thread(target=lambda: result.append(RoboclawBackend(cfg).serve_sim(stop)), daemon=True)
    server.start()
    try:
        deadline = time.monotonic() + 5.0
        while not Path(link).exists() and time.monotonic() < deadline:
            time.sleep(0.01)
        hw = RoboclawBackend(cfg).build_hardware()
        try:
            port = hw.ports[0]
            hw.right.request_enable(0.0)
            hw.left.request_enable(0.0)
            for _ in range(300):
                now = time.monotonic()
                port.poll(now)
                if hw.right.status().armed and hw.left.status().armed:
                    break
                hw.right.set_wheel_speed(0.0, now)
                hw.left.set_wheel_speed(0.0, now)
                port.end_cycle(now)
                time.sleep(0.01)
            assert hw.right.status().armed and hw.left.status().armed
        finally:
            hw.close()
    finally:
        stop.set()
        server.join(5.0)
    assert result == [0]
    assert f"linked at {link}" in capsys.readouterr().out
