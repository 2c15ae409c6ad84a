"""The backend seam: one registry of drive types (the config's schemas -> backends), lazy protocol libraries."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from wmr_drive.backends import Backend, LockstepSim, backend_class, backend_for, drive_schemas
from wmr_drive.backends.base import SimLink
from wmr_drive.backends.registry import DRIVE_TYPES
from wmr_drive.backends.sim_params import sim_fault_params, sim_wheel_params
from wmr_drive.config import (
    Config,
    ConfigError,
    DrivesConfig,
    OdriveDriveConfig,
    RoboclawDriveConfig,
    SimConfig,
    from_mapping,
    load,
)

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = {"odrive": "sim.yaml", "cia402": "sim-cia402.yaml", "roboclaw": "sim-roboclaw.yaml"}


def test_every_registered_drive_type_decodes_as_its_own_schema_and_builds_its_backend() -> None:
    names = [t.name for t in DRIVE_TYPES]
    assert names == ["odrive", "cia402", "roboclaw"]
    assert drive_schemas() == tuple(t.schema for t in DRIVE_TYPES)
    for t in DRIVE_TYPES:
        cfg = load(REPO / "config" / EXAMPLE[t.name])
        assert type(cfg.drives.right) is t.schema and type(cfg.drives.left) is t.schema
        cls = backend_class(t.name)
        assert issubclass(cls, Backend)
        backend = backend_for(cfg)
        assert type(backend) is cls and isinstance(backend, Backend)


def test_the_registry_gives_each_config_drive_schema_its_backend(monkeypatch: pytest.MonkeyPatch) -> None:
    from wmr_drive.backends import registry
    from wmr_drive.config.drives import DRIVE_SCHEMAS

    assert tuple(t.schema for t in DRIVE_TYPES) == DRIVE_SCHEMAS  # the config's order: odrive is the default
    monkeypatch.setattr(registry, "DRIVE_SCHEMAS", DRIVE_SCHEMAS[:2])  # a backend without its schema
    with pytest.raises(RuntimeError, match=r"drive schemas \['odrive', 'cia402'\] and backends .* differ"):
        registry._drive_types()


def test_an_unregistered_type_is_refused_by_the_schema() -> None:
    with pytest.raises(ConfigError, match=r"drives\.right\.type: Invalid value 'stepper'"):
        from_mapping({"drives": {"right": {"type": "stepper", "node_id": 1}}}, "t.yaml")


def test_mixed_drive_types_are_refused_by_the_backend_lookup_too() -> None:
    # Built directly (no file): the config's own cross-field check did not run.
    cfg = Config(drives=DrivesConfig(right=OdriveDriveConfig(node_id=0), left=RoboclawDriveConfig(port="/dev/x")))
    with pytest.raises(ConfigError, match="right is 'odrive' but left is 'roboclaw'"):
        backend_for(cfg)


def test_a_backend_refuses_drives_of_another_type() -> None:
    from wmr_drive.backends.roboclaw import RoboclawBackend

    with pytest.raises(ConfigError, match=r"drives\.right\.type: expected roboclaw"):
        RoboclawBackend(load(REPO / "config" / "sim.yaml"))


def test_a_backend_refuses_a_link_of_another_backend() -> None:
    can_cfg = load(REPO / "config" / "sim.yaml")
    serial_cfg = load(REPO / "config" / "sim-roboclaw.yaml")
    with backend_for(serial_cfg).lockstep_sim() as sim:
        assert isinstance(sim, LockstepSim) and isinstance(sim.link, SimLink)
        with pytest.raises(TypeError, match="cannot reach the drives"):
            backend_for(can_cfg).build_hardware(sim_link=sim.link)


def test_lockstep_sims_hand_out_the_robot_itself_and_a_typed_link() -> None:
    from sim_bus.robot import SimRobot
    from wmr_drive.backends.can_family import VirtualCanLink

    cfg = load(REPO / "config" / "sim.yaml", ["sim.start_pose=[1.0, 2.0, 0.5]"])
    with backend_for(cfg).lockstep_sim(channel="wmr-test-backends-can1") as sim:
        assert isinstance(sim.robot, SimRobot) and not hasattr(sim.robot, "link")
        assert sim.link == VirtualCanLink("wmr-test-backends-can1")
        sim.robot.advance_to(0.05)  # nobody commands the drives: the robot stays where it started
        assert sim.robot.truth_pose == pytest.approx((1.0, 2.0, 0.5))


def test_sim_params_take_each_wheels_own_values() -> None:
    sim = SimConfig(right_wheel_radius_m=0.1, left_wheel_radius_m=0.12, right_slip_fraction=0.01,
                    left_slip_fraction=0.02, right_speed_loss_rad_s=0.3, left_speed_loss_rad_s=0.4,
                    motor_time_constant_s=0.05)
    right, left = sim_wheel_params(sim, "right", 2.0, 100), sim_wheel_params(sim, "left", 3.0, 0)
    assert (right.radius_m, right.slip_fraction, right.speed_loss_rad_s) == (0.1, 0.01, 0.3)
    assert (left.radius_m, left.slip_fraction, left.speed_loss_rad_s) == (0.12, 0.02, 0.4)
    assert (right.gear_ratio, right.encoder_counts_per_rev, left.gear_ratio) == (2.0, 100, 3.0)
    assert right.motor_time_constant_s == left.motor_time_constant_s == 0.05
    cfg = from_mapping({"sim": {"faults": {"silence": ["left"], "delay_s": 0.01}}})
    assert cfg.sim is not None
    faults = sim_fault_params(cfg.sim)
    assert faults.silence == frozenset({"left"}) and faults.delay_s == 0.01 and faults.error == frozenset()


def test_the_config_and_a_backend_load_only_the_libraries_of_that_drive_type() -> None:
    code = (
        "import sys\n"
        "import wmr_drive.config as c\n"
        "heavy = ('can', 'canopen', 'serial', 'sim_bus', 'drivers')\n"
        "print(sorted(m for m in heavy if m in sys.modules))\n"
        "print(sorted(m for m in sys.modules if m.startswith('wmr_drive.') and m != 'wmr_drive.config'"
        " and not m.startswith('wmr_drive.config.')))\n"
        "from wmr_drive.backends import backend_for\n"
        f"backend_for(c.load({str(REPO / 'config' / 'sim.yaml')!r}))\n"
        "print(sorted(m for m in heavy if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True,
                         timeout=60).stdout.splitlines()
    assert out[1] == "[]"  # the config (schemas included) loads nothing else of wmr_drive: no backend
    assert [out[0], out[2]] == ["[]", "['can', 'drivers']"]  # odrive: python-can; no canopen, no serial, no sim
