"""`sim.track_half_width_m`, `sim.slip_noise_m`, `sim.faults.slip_events`, `sim.pose_fixes`: schema and mapping."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest

from sim_bus.ground import SlipEvent
from wmr_drive.backends import backend_for
from wmr_drive.backends.roboclaw import sim_params_from
from wmr_drive.config import ConfigError, load

REPO = Path(__file__).resolve().parents[2]


def _sim_params(config: str, *overrides: str) -> Any:
    cfg = load(REPO / "config" / config, list(overrides))
    if config == "sim-roboclaw.yaml":
        return sim_params_from(cfg)
    return backend_for(cfg).sim_params()  # type: ignore[attr-defined]


@pytest.mark.parametrize("config", ["sim.yaml", "sim-cia402.yaml", "sim-roboclaw.yaml"])
def test_the_true_track_defaults_to_the_believed_one_and_can_differ(config: str) -> None:
    assert _sim_params(config).track_half_width_m == 0.32
    assert _sim_params(config, "robot.track_half_width_m=0.30").track_half_width_m == 0.30
    differ = _sim_params(config, "sim.track_half_width_m=0.3296")
    assert differ.track_half_width_m == 0.3296


@pytest.mark.parametrize("config", ["sim.yaml", "sim-roboclaw.yaml"])
def test_defaults_add_no_ground_model_and_no_fix_source(config: str) -> None:
    p = _sim_params(config)
    assert not p.ground.active
    assert p.pose_fixes is None


def test_slip_noise_events_and_seed_reach_the_ground_model() -> None:
    p = _sim_params("sim.yaml", "sim.slip_noise_m=2.5e-5", "sim.seed=7",
                    "sim.faults.slip_events=[{wheel: right, start_s: 60, duration_s: 2, fraction: 0.3}]")
    assert p.ground.slip_noise_m == 2.5e-5
    assert p.ground.seed == 7
    assert p.ground.slip_events == (SlipEvent("right", 60.0, 2.0, 0.3),)


def test_pose_fixes_map_onto_the_source_parameters() -> None:
    p = _sim_params("sim-roboclaw.yaml", "sim.seed=3",
                    "sim.pose_fixes={rate_hz: 5, sigma_xy_m: 0.01, latency_s: 0.2, stop_s: 60, "
                    "lever_arm_m: [0.15, 0], frame_scale: 1.01, outlier_fraction: 0.05}")
    f = p.pose_fixes
    assert (f.rate_hz, f.sigma_xy_m, f.latency_s, f.stop_s, f.lever_arm_m, f.frame_scale, f.outlier_fraction,
            f.seed) == (5.0, 0.01, 0.2, 60.0, (0.15, 0.0), 1.01, 0.05, 3)
    assert _sim_params("sim.yaml", "sim.pose_fixes={}").pose_fixes.stop_s == math.inf


def test_first_offset_and_frame_shift_reach_the_source() -> None:
    p = _sim_params("sim.yaml", "sim.pose_fixes={first_offset_m: [0.5, 0], first_offset_count: 2, "
                    "frame_shift: {at_s: 60, x_m: 0.3, theta_rad: 0.1}}")
    f = p.pose_fixes
    assert f.first_offset_m == (0.5, 0.0) and f.first_offset_count == 2
    assert f.frame_shift is not None
    assert (f.frame_shift.at_s, f.frame_shift.x_m, f.frame_shift.y_m, f.frame_shift.theta_rad) == (60.0, 0.3, 0.0, 0.1)
    default = _sim_params("sim.yaml", "sim.pose_fixes={}").pose_fixes
    assert default.first_offset_count == 0 and default.frame_shift is None


@pytest.mark.parametrize(("override", "message"), [
    ("sim.track_half_width_m=0", "sim.track_half_width_m"),
    ("sim.slip_noise_m=-1", "sim.slip_noise_m"),
    ("sim.faults.slip_events=[{wheel: middle, start_s: 1, duration_s: 1, fraction: 0.3}]", "wheel"),
    ("sim.faults.slip_events=[{wheel: right, start_s: 1, duration_s: 1, fraction: 1.3}]", "fraction"),
    ("sim.pose_fixes={rate_hz: 0}", "sim.pose_fixes.rate_hz"),
    ("sim.pose_fixes={sigma_xy: 0.01}", "sigma_xy"),
    ("sim.pose_fixes={frame_scale: 3}", "frame_scale"),
    ("sim.pose_fixes={first_offset_count: -1}", "sim.pose_fixes.first_offset_count"),
    ("sim.pose_fixes={frame_shift: {x_m: 0.3}}", "at_s"),
    ("sim.pose_fixes={first_offset_m: [1e9, 0]}", "sim.pose_fixes.first_offset_m"),
])
def test_bad_values_name_their_key(override: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        load(REPO / "config" / "sim.yaml", [override])


def test_fixes_that_stop_before_they_start_are_a_config_error() -> None:
    with pytest.raises(ConfigError, match=r"sim\.pose_fixes\.stop_s"):
        _sim_params("sim.yaml", "sim.pose_fixes={start_s: 10, stop_s: 5}")
