"""`sim.wiring` and the per-wheel dynamics keys: validation, defaults, and their mapping onto the simulator."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from wmr_drive.backends import backend_for
from wmr_drive.backends.roboclaw import sim_params_from
from wmr_drive.config import ConfigError, load

REPO = Path(__file__).resolve().parents[2]
CONFIGS = ["sim.yaml", "sim-cia402.yaml", "sim-roboclaw.yaml", "sim-hub.yaml"]


def _sim_params(config: str, *overrides: str) -> Any:
    cfg = load(REPO / "config" / config, list(overrides))
    if config == "sim-roboclaw.yaml":
        return sim_params_from(cfg)
    return backend_for(cfg).sim_params()  # type: ignore[attr-defined]


def _mounts(p: Any) -> dict[str, Any]:
    if hasattr(p, "right_axis"):
        return {"right": p.right_axis, "left": p.left_axis}
    return {"right": p.right, "left": p.left}


def _key(mount: Any) -> Any:
    return mount.node_id if hasattr(mount, "node_id") else (mount.address, mount.channel)


@pytest.mark.parametrize("config", CONFIGS)
def test_absent_wiring_is_what_the_drives_section_believes(config: str) -> None:
    cfg = load(REPO / "config" / config)
    p = _sim_params(config)
    for wheel, mount in _mounts(p).items():
        d = getattr(cfg.drives, wheel)
        assert _key(mount) == (d.node_id if hasattr(d, "node_id") else (d.address, d.channel))
        assert (mount.direction, mount.gear_ratio) == (d.direction, d.gear_ratio)
        assert (p.right_wheel if wheel == "right" else p.left_wheel).gear_ratio == d.gear_ratio
        assert p.right_wheel.motor_delay_s == 0.0 and p.left_wheel.motor_delay_s == 0.0


SWAPS = {
    "sim.yaml": ("node_id", 1, 0),
    "sim-hub.yaml": ("node_id", 1, 0),
    "sim-cia402.yaml": ("node_id", 2, 1),
    "sim-roboclaw.yaml": ("channel", 2, 1),  # RoboClaw channels as numbers; "M2"/"M1" work alike
}


@pytest.mark.parametrize("config", CONFIGS)
def test_a_swapped_reversed_and_geared_wiring_reaches_the_emulated_drives(config: str) -> None:
    field, right_id, left_id = SWAPS[config]
    p = _sim_params(config, f"sim.wiring.right.{field}={right_id}", f"sim.wiring.left.{field}={left_id}",
                    "sim.wiring.right.direction=-1", "sim.wiring.left.gear_ratio=1.08")
    mounts = _mounts(p)
    if field == "node_id":
        assert (mounts["right"].node_id, mounts["left"].node_id) == (right_id, left_id)
    else:
        assert (mounts["right"].channel, mounts["left"].channel) == (f"M{right_id}", f"M{left_id}")
    assert mounts["right"].direction == -1  # the true sign of the right wheel's motor
    assert mounts["left"].direction == -1  # as drives.left believes
    assert mounts["left"].gear_ratio == 1.08 and p.left_wheel.gear_ratio == 1.08  # one physical gear
    assert mounts["right"].gear_ratio == 1.0


def test_the_firmware_of_a_swapped_odrive_follows_the_drive_not_the_wheel() -> None:
    p = _sim_params("sim.yaml", "sim.odrive_firmware={right: '0.6', left: '0.5'}",
                    "sim.wiring.right.node_id=1", "sim.wiring.left.node_id=0")
    assert type(p.left_axis).__name__ == "Odrive06Mount" and p.left_axis.node_id == 0  # drives.right's device
    assert type(p.right_axis).__name__ == "AxisMount" and p.right_axis.node_id == 1


@pytest.mark.parametrize(("config", "overrides", "expected"), [
    ("sim.yaml", ["sim.wiring.right.node_id=1"], "sim.wiring.left.node_id: both wheels are wired to drives.left"),
    ("sim.yaml", ["sim.wiring.left.node_id=0"], "sim.wiring.left.node_id: both wheels are wired to drives.right"),
    ("sim.yaml", ["sim.wiring.right.node_id=5"], "sim.wiring.right.node_id: expected the drive of node_id 0"),
    ("sim-cia402.yaml", ["sim.wiring.left.node_id=3"], "sim.wiring.left.node_id: expected the drive of node_id 1"),
    ("sim-roboclaw.yaml", ["sim.wiring.left.channel=M1"], "sim.wiring.left.channel: both wheels are wired"),
    ("sim-roboclaw.yaml", ["sim.wiring.left.address=0x81"], "sim.wiring.left.address: expected the drive of "
                                                             "address 0x80 channel M1"),
    ("sim-roboclaw.yaml", ["sim.wiring.left.node_id=1"], "sim.wiring.left.node_id: a RoboClaw channel is wired"),
    ("sim.yaml", ["sim.wiring.left.channel=2"], "sim.wiring.left: a CAN drive is wired by node_id"),
    ("sim.yaml", ["sim.wiring.left.direction=0"], "sim.wiring.left.direction"),
    ("sim.yaml", ["sim.wiring.left.gear_ratio=0"], "sim.wiring.left.gear_ratio"),
    ("sim-roboclaw.yaml", ["sim.wiring.left.channel=3"], "sim.wiring.left.channel"),
    ("sim.yaml", ["sim.motor_delay_s=-0.01"], "sim.motor_delay_s"),
    ("sim.yaml", ["sim.left_motor_delay_s=11"], "sim.left_motor_delay_s"),
    ("sim.yaml", ["sim.right_motor_time_constant_s=-1"], "sim.right_motor_time_constant_s"),
    ("sim.yaml", ["sim.wiring.middle={}"], "sim.wiring"),
])
def test_a_bad_wiring_or_dead_time_is_a_config_error_naming_file_and_key(config: str, overrides: list[str],
                                                                        expected: str) -> None:
    with pytest.raises(ConfigError) as err:
        load(REPO / "config" / config, overrides)
    assert str(err.value).startswith(str(REPO / "config" / config) + ": ")
    assert expected in str(err.value)


def test_shared_dynamics_with_per_wheel_overrides() -> None:
    p = _sim_params("sim.yaml", "sim.motor_delay_s=0.03", "sim.left_motor_delay_s=0.05",
                    "sim.right_motor_time_constant_s=0.08")
    assert (p.right_wheel.motor_delay_s, p.left_wheel.motor_delay_s) == (0.03, 0.05)
    assert (p.right_wheel.motor_time_constant_s, p.left_wheel.motor_time_constant_s) == (0.08, 0.02)
    q = _sim_params("sim-roboclaw.yaml", "sim.right_motor_delay_s=0.04", "sim.left_motor_time_constant_s=0.1")
    assert (q.right_wheel.motor_delay_s, q.left_wheel.motor_delay_s) == (0.04, 0.0)
    assert (q.right_wheel.motor_time_constant_s, q.left_wheel.motor_time_constant_s) == (0.02, 0.1)
