"""Bring-up and arming errors name their root cause first, and a definitive refusal fails start-up at once.

The full lock-step stack with CiA 402 drives (daemon loop, driver, emulated drives, plant). The
refusal is the drive's own: its EDS marks an object the daemon maps into a TPDO as not
PDO-mappable, so the emulated drive answers the mapping with SDO abort 0x06040041 ("object
cannot be mapped to the PDO"), exactly what a real drive does; then the drive never starts its
producer heartbeat (a later step), which used to hide the cause behind "heartbeat missing"
after the full arm timeout.
"""

from __future__ import annotations

import re
import time
import uuid
from pathlib import Path
from typing import Any

from drivers.cia402 import DEFAULT_EDS_PATH
from tests.integration.hub_helpers import start, stop
from wmr_drive.cli.app import simulate
from wmr_drive.config import Config, load

REPO = Path(__file__).resolve().parents[2]
SIM_YAML = REPO / "config" / "sim-cia402.yaml"
DIAGONAL = {"kind": "line", "start": [0, 0], "end": [10, 10], "speed": 0.1}


def eds_with_unmappable_velocity(tmp_path: Path) -> Path:
    """The generic EDS with 0x606C (velocity actual value) not PDO-mappable."""
    text = DEFAULT_EDS_PATH.read_text()
    section = re.search(r"\[606C\][^\[]*", text)
    assert section is not None and "PDOMapping=1" in section.group(0)
    path = tmp_path / "no-velocity-mapping.eds"
    path.write_text(text.replace(section.group(0), section.group(0).replace("PDOMapping=1", "PDOMapping=0")))
    return path


class Watch:
    """Records when the core first left STARTING and what both emulated drives did."""

    def __init__(self) -> None:
        self.fault_t_s: float | None = None
        self.states: list[str] = []
        self.enabled_ever: set[str] = set()

    def __call__(self, t_s: float, core: Any, robot: Any) -> None:
        self.states.append(core.state)
        if self.fault_t_s is None and core.state == "FAULT":
            self.fault_t_s = t_s
        self.enabled_ever |= {w for w, a in getattr(robot, "axes", {}).items() if a.armed}  # CAN drives


def config(*overrides: str) -> Config:
    return load(SIM_YAML, list(overrides))


def test_an_sdo_abort_during_bring_up_fails_start_up_within_0_5_s_naming_wheel_node_object_and_code(
    tmp_path: Path,
) -> None:
    eds = eds_with_unmappable_velocity(tmp_path)
    watch = Watch()
    summary = simulate(config(f"drives.right.eds={eds}"), DIAGONAL, 1.0, on_cycle=watch)
    failure = summary["startup_failure"]
    assert failure is not None
    assert failure.startswith("arming failed: right drive: error 0x06040041 (node 1: bring-up failed: SDO abort "
                              "0x06040041 (object cannot be mapped to the PDO) on write 0x1A01:")
    assert "TPDO2" in failure and "heartbeat" not in failure
    assert watch.fault_t_s is not None and watch.fault_t_s <= 0.5
    assert set(watch.states) <= {"STARTING", "FAULT"}  # never armed, never moved
    assert watch.enabled_ever == set()
    assert summary["state"] == "FAULT"


def test_without_the_refusal_the_same_stack_arms(tmp_path: Path) -> None:
    """The control case: the unmodified EDS copied to a file arms within the usual time."""
    eds = tmp_path / "copy.eds"
    eds.write_text(DEFAULT_EDS_PATH.read_text())
    watch = Watch()
    summary = simulate(config(f"drives.right.eds={eds}"), DIAGONAL, 1.0, on_cycle=watch)
    assert summary["startup_failure"] is None
    assert watch.enabled_ever == {"right", "left"}


def test_an_arming_timeout_names_a_drive_error_before_the_other_wheels_missing_heartbeat() -> None:
    """Right drive silent (a consequence), left drive in FAULT with its EMCY (the cause): the cause wins."""
    cfg = config("sim.faults.error=[left]", "sim.faults.silence=[right]", "safety.arm_timeout_s=0.5")
    summary = simulate(cfg, DIAGONAL, 1.0)
    assert summary["startup_failure"].startswith("arming timed out after 0.5 s: left drive: error 0x00002310 "
                                                 "(node 2: EMCY 0x2310")


def test_a_roboclaw_that_is_not_the_expected_model_fails_start_up_at_once_and_never_gets_a_command() -> None:
    cfg = load(REPO / "config" / "sim-roboclaw.yaml",
               ["drives.right.expect_version=2x60a", "drives.left.expect_version=2x60a"])
    watch = Watch()
    speed_commands: list[int] = []
    summary = simulate(cfg, DIAGONAL, 1.0,
                       on_cycle=lambda t_s, core, robot: (watch(t_s, core, robot), speed_commands.append(
                           robot.speed_commands())))
    assert summary["startup_failure"] == (
        "arming failed: right drive: error 0x80000000 (roboclaw-sim: address 0x80 answers 'USB Roboclaw 2x15a "
        "v4.2.8', expected a version containing '2x60a'), state WRONG_CONTROLLER")
    assert watch.fault_t_s is not None and watch.fault_t_s <= 0.05
    assert max(speed_commands) == 0  # not even a zero speed went to the wrong controller


def test_run_in_real_time_exits_3_on_a_refusal_long_before_the_arm_timeout(tmp_path: Path) -> None:
    """`wmr-drive run` with the embedded simulator: exit 3 naming the refusal, the 30 s arm timeout unused."""
    eds = eds_with_unmappable_velocity(tmp_path)
    t0 = time.monotonic()
    channel = f"wmr-{uuid.uuid4().hex[:8]}"
    daemon = start(["run", "--config", str(SIM_YAML), "--no-telemetry", "--set", f"bus.channel={channel}",
                    "--set", f"drives.right.eds={eds}", "--set", "safety.arm_timeout_s=30"])
    try:
        daemon.wait(timeout=25.0)
    finally:
        code, out = stop(daemon)
    assert time.monotonic() - t0 < 25.0  # the process, imports included: nowhere near the 30 s arm timeout
    assert code == 3, out
    assert "arming failed: right drive: error 0x06040041 (node 1: bring-up failed: SDO abort 0x06040041" in out
