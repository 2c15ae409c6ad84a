"""Cross-field rules of `localization` and `sim.pose_fixes`: a config that passes `check-config` runs.

Before these rules, reversed bounds passed `check-config` and crashed `simulate`/`run` with a
ValueError traceback (exit 1) when the core's LocalizationParams were built.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from wmr_drive.cli.localization_setup import localization_params_from
from wmr_drive.cli.main import EXIT_CONFIG, main
from wmr_drive.config import ConfigError, load
from wmr_drive.tools.calibrate.guided import guided_config

REPO = Path(__file__).resolve().parents[2]
SIM = str(REPO / "config" / "sim.yaml")

# (override, the key path the error must name)
_REJECTED = [
    ("localization.multiplier_bounds=[1.4, 0.6]", "localization.multiplier_bounds"),
    ("localization.multiplier_bounds=[1.0, 1.0]", "localization.multiplier_bounds"),
    ("localization.track_bounds_fraction=[1.2, 0.9]", "localization.track_bounds_fraction"),
    ("localization.track_bounds_fraction=[1.05, 1.3]", "localization.track_bounds_fraction"),  # excludes 1.0
    ("localization.track_bounds_fraction=[0.7, 0.95]", "localization.track_bounds_fraction"),
    ("localization.guard_probability=0.9995", "localization.guard_probability"),  # not below the gate's 0.999
    ("localization.guard_hold_s=0", "localization.guard_hold_s"),
    ("localization.apply_max_sigma_multiplier=0", "localization.apply_max_sigma_multiplier"),
    ("localization.apply_max_sigma_track_fraction=0", "localization.apply_max_sigma_track_fraction"),
    ("sim.pose_fixes={start_s: 5, stop_s: 2}", "sim.pose_fixes.stop_s"),
    ("sim.pose_fixes={start_s: 5, stop_s: 5}", "sim.pose_fixes.stop_s"),
]


@pytest.mark.parametrize(("override", "key"), _REJECTED)
def test_check_config_rejects_what_would_crash_or_do_nothing_naming_file_and_key(
        override: str, key: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check-config", SIM, "--set", "localization.enabled=true", "--set", override]) == EXIT_CONFIG
    err = capsys.readouterr().err
    assert f"config error: {SIM}: {key}: expected" in err.replace("Expected", "expected")


@pytest.mark.parametrize("override", [o for o, _ in _REJECTED[:3]])
def test_simulate_gives_the_config_error_not_a_traceback(override: str, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["simulate", "--config", SIM, "--set", "localization.enabled=true", "--set", override,
                 "--trajectory", '{"kind": "line", "length": 0.1, "speed": 0.1}', "--duration", "0.05"])
    assert code == EXIT_CONFIG
    assert "config error:" in capsys.readouterr().err


@pytest.mark.parametrize("override", [
    "localization.multiplier_bounds=[0.99, 1.01]",
    "localization.multiplier_bounds=[1.0, 1.4]",  # the nominal on a bound: allowed
    "localization.track_bounds_fraction=[1.0, 1.25]",
    "localization.track_bounds_fraction=[0.8, 1.0]",
    "localization.guard_probability=0.998",
    "localization.guard_hold_s=0.001",
    "localization.apply_max_sigma_multiplier=1e-6",
])
def test_every_accepted_edge_builds_the_core_parameters(override: str) -> None:
    cfg = load(SIM, ["localization.enabled=true", override])
    assert localization_params_from(cfg) is not None  # raised ValueError before for several of these


def test_the_multiplier_bounds_must_hold_the_configured_multipliers_when_localization_is_on() -> None:
    for side in ("right", "left"):
        with pytest.raises(ConfigError, match=rf"localization\.multiplier_bounds: expected .*robot\.{side}_radius"):
            load(SIM, ["localization.enabled=true", f"robot.{side}_radius_multiplier=1.5"])
    # off: the bounds are not used, so an existing config with such a multiplier stays valid
    assert load(SIM, ["robot.right_radius_multiplier=1.5"]).robot.right_radius_multiplier == 1.5
    assert load(SIM, ["localization.enabled=true", "robot.right_radius_multiplier=1.5",
                      "localization.multiplier_bounds=[0.6, 1.6]"]).localization.enabled


def test_calibrate_fixes_which_switches_localization_on_applies_the_rule_too() -> None:
    cfg = load(SIM, ["robot.left_radius_multiplier=0.5", "sim.pose_fixes={rate_hz: 5}"])
    with pytest.raises(ConfigError, match=r"robot\.left_radius_multiplier \(0\.5\)"):
        guided_config(cfg, seed=None)
    with pytest.raises(ConfigError, match=r"robot\.left_radius_multiplier"):
        guided_config(cfg, seed=None, live=True)
    ok = load(SIM, ["sim.pose_fixes={rate_hz: 5}"])
    assert guided_config(ok, seed=3).localization.enabled


def test_a_pose_fix_window_that_starts_before_it_stops_is_accepted() -> None:
    pf = load(SIM, ["sim.pose_fixes={start_s: 5, stop_s: 5.2}"]).sim
    assert pf is not None and pf.pose_fixes is not None and pf.pose_fixes.stop_s == 5.2
