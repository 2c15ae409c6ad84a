"""`wmr-drive calibrate fixes --live`: the guided run in real time, the fixes over Zenoh on `<prefix>/fix`.

The config's robot is the embedded simulator (a virtual CAN bus: the path of real drives), its
`sim.pose_fixes` published by FixPublisher on `<prefix>/fix` and received by the daemon's own
subscriber, as from a real source. This test's Zenoh peer listens on a free loopback port (no
multicast scouting) and the tool connects to it, so the test sees the fixes (ground truth plus
5 mm of noise) as a third party; a third node on the virtual bus sees every command the drives get.
Short, loose settings: each run takes about 20 s of real time.
"""

from __future__ import annotations

import json
import struct
import threading
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can
import pytest
import zenoh

from tests.system.telemetry_helpers import free_port, peer_mapping
from wmr_drive.cli.main import main
from wmr_drive.config import load
from wmr_drive.runtime.calibration_store import load_calibration
from wmr_drive.telemetry.session import close_session, open_session
from wmr_drive.tools.calibrate.fixes import GuidedOptions, run_guided
from wmr_drive.tools.calibrate.fixes_live import LiveFixSession

REPO = Path(__file__).resolve().parents[2]
CONFIG = str(REPO / "config" / "sim.yaml")
CMD_SET_AXIS_STATE, CMD_SET_INPUT_VEL, IDLE = 0x07, 0x0D, 1  # ODrive CANSimple
FAST = ["--straight", "0.3", "--radius", "0.3", "--speed", "0.3", "--max-loops", "1",
        "--max-sigma-pct", "5", "--max-sigma-track-pct", "10", "--nis-band", "0.2", "5"]
TRUE_C_R = 0.09 / 0.11


@dataclass
class Rig:
    """This test's view: the fixes on Zenoh, the frames on the bus, and the tool's --set options."""

    port: int
    channel: str
    fixes: list[dict[str, Any]] = field(default_factory=list)
    frames: list[tuple[int, bytes]] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def sets(self, pose_fixes: str | None) -> list[str]:
        zenoh_cfg = (f'telemetry.zenoh={{mode: peer, connect/endpoints: ["tcp/127.0.0.1:{self.port}"], '
                     'scouting/multicast/enabled: false}')
        out = ["--set", f"bus.channel={self.channel}", "--set", zenoh_cfg, "--set", "robot.id=sim1",
               "--set", "sim.right_wheel_radius_m=0.09"]
        return out + ([] if pose_fixes is None else ["--set", f"sim.pose_fixes={pose_fixes}"])

    def commands(self, node: int, cmd: int) -> list[float | int]:
        fmt = "<f" if cmd == CMD_SET_INPUT_VEL else "<I"
        with self.lock:
            return [struct.unpack_from(fmt, data)[0] for can_id, data in self.frames
                    if can_id >> 5 == node and can_id & 0x1F == cmd]

    def ended_stopped(self, node: int) -> bool:
        """The drive's last velocity command is zero and its last state request IDLE, after it."""
        with self.lock:
            mine = [(i, can_id & 0x1F, data) for i, (can_id, data) in enumerate(self.frames) if can_id >> 5 == node]
        vel = [(i, struct.unpack_from("<f", d)[0]) for i, c, d in mine if c == CMD_SET_INPUT_VEL]
        states = [(i, struct.unpack_from("<I", d)[0]) for i, c, d in mine if c == CMD_SET_AXIS_STATE]
        if not states or states[-1][1] != IDLE:
            return False
        return not vel or (vel[-1][1] == 0.0 and vel[-1][0] < states[-1][0])


@pytest.fixture
def rig() -> Iterator[Rig]:
    r = Rig(port=free_port(), channel=f"wmr-cfl-{uuid.uuid4().hex[:8]}")
    session = open_session(peer_mapping(r.port), None)
    bus = can.Bus(interface="virtual", channel=r.channel)
    stop = threading.Event()

    def on_fix(sample: zenoh.Sample) -> None:
        with r.lock:
            r.fixes.append(json.loads(sample.payload.to_bytes()))

    def read_bus() -> None:
        while not stop.is_set():
            msg = bus.recv(0.05)
            if msg is not None:
                with r.lock:
                    r.frames.append((msg.arbitration_id, bytes(msg.data)))

    sub = session.declare_subscriber("wmr/sim1/fix", on_fix)
    reader = threading.Thread(target=read_bus, daemon=True)
    reader.start()
    try:
        yield r
    finally:
        stop.set()
        reader.join(2.0)
        bus.shutdown()
        sub.undeclare()
        close_session(session)


def test_the_live_run_drives_the_path_learns_the_wheel_and_writes_on_yes(
        rig: Rig, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    state = tmp_path / "calibration.json"
    code = main(["calibrate", "--config", CONFIG, *rig.sets("{rate_hz: 10, sigma_xy_m: 0.005, latency_s: 0.05}"),
                 "fixes", "--live", *FAST, "--state-file", str(state), "--yes", "--json"])
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert code == 0 and out["accepted"], out
    # The robot drove the path: the fixes (ground truth + 5 mm) span the leg and both 0.3 m circles.
    with rig.lock:
        xs, ys = [f["x_m"] for f in rig.fixes], [f["y_m"] for f in rig.fixes]
    assert len(xs) > 50 and max(ys) - min(ys) > 1.0 and max(xs) - min(xs) > 0.5, (len(xs), xs[-1:], ys[-1:])
    # The estimate moved from the nominal 1.0 toward the worn wheel's true 0.818 (and C_l stayed).
    est = out["estimate"]
    assert abs(est["right_radius_multiplier"] - TRUE_C_R) < 0.25 * (1.0 - TRUE_C_R), est
    assert abs(est["left_radius_multiplier"] - 1.0) < 0.03 and est["accepted"] > 50
    assert out["time_s"] < 40 and "sim_time_s" not in out and "error_fraction" not in out
    record = load_calibration(state)
    assert record is not None and record.right_radius_multiplier == pytest.approx(est["right_radius_multiplier"])
    # Both drives were driven, and ended on zero velocity, then IDLE (disabled).
    for node in (0, 1):
        assert any(abs(v) > 0.2 for v in rig.commands(node, CMD_SET_INPUT_VEL)), node  # [turn/s]
        assert rig.ended_stopped(node), node


def test_without_yes_an_accepted_live_run_writes_nothing(rig: Rig, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    state = tmp_path / "calibration.json"
    code = main(["calibrate", "--config", CONFIG, *rig.sets("{rate_hz: 10, sigma_xy_m: 0.005, latency_s: 0.05}"),
                 "fixes", "--live", *FAST, "--radius", "0.2", "--state-file", str(state), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["accepted"], out
    assert not state.exists()
    assert rig.ended_stopped(0) and rig.ended_stopped(1)


def test_no_fix_fails_fast_without_moving_and_names_the_key(rig: Rig, tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    state = tmp_path / "calibration.json"
    t0 = time.monotonic()
    code = main(["calibrate", "--config", CONFIG, *rig.sets(None), "fixes", "--live", *FAST,
                 "--init-timeout", "1.5", "--state-file", str(state), "--yes"])
    err = capsys.readouterr().err
    assert code == 3 and time.monotonic() - t0 < 10
    assert ("no pose fix on wmr/sim1/fix within 1.5 s: is the source running? "
            f"zenoh endpoints: connect tcp/127.0.0.1:{rig.port}") in err
    assert "received 0 fix message(s)" in err and not state.exists()
    for node in (0, 1):  # never moved; zero and IDLE at the end
        assert not any(abs(v) > 0.0 for v in rig.commands(node, CMD_SET_INPUT_VEL)), node
        assert rig.ended_stopped(node), node


def test_fixes_that_stop_mid_run_abort_it_and_stop_the_robot(rig: Rig, tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    # The source dies 4 s into the simulation (the straight leg is over, the figure-8 under way).
    state = tmp_path / "calibration.json"
    code = main(["calibrate", "--config", CONFIG, *rig.sets("{rate_hz: 10, sigma_xy_m: 0.005, stop_s: 4.0}"),
                 "fixes", "--live", *FAST, "--fix-timeout", "1", "--state-file", str(state), "--yes"])
    err = capsys.readouterr().err
    assert code == 3, err
    assert "estimator lost: no pose fix accepted on wmr/sim1/fix for more than 1 s" in err
    assert "the robot was stopped, nothing written" in err and not state.exists()
    for node in (0, 1):
        assert any(abs(v) > 0.2 for v in rig.commands(node, CMD_SET_INPUT_VEL)), node  # it was moving [turn/s]
        assert rig.ended_stopped(node), node


def test_ctrl_c_while_driving_stops_the_robot(rig: Rig) -> None:
    # Ctrl-C is a KeyboardInterrupt in the main thread, wherever it waits: here raised right after
    # the straight leg, as the figure-8 is about to start.
    sets = rig.sets("{rate_hz: 10, sigma_xy_m: 0.005}")
    cfg = load(CONFIG, [sets[i + 1] for i in range(0, len(sets), 2)] + ["localization.enabled=true"])

    def progress(text: str) -> None:
        if text.startswith("straight leg"):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt), LiveFixSession(cfg) as session:
        session.start()
        run_guided(session, GuidedOptions(straight_m=0.3, speed_m_s=0.3), progress)
    assert session.core.stopped.is_set()  # the control thread sent zero and IDLE
    for node in (0, 1):
        assert any(abs(v) > 0.2 for v in rig.commands(node, CMD_SET_INPUT_VEL)), node  # [turn/s]
        assert rig.ended_stopped(node), node
