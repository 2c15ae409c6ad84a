"""wmr_drive.tools.identify.twin: the identified dynamics land in the sim section, nothing else moves."""

from __future__ import annotations

import pytest

from wmr_drive.tools.identify.fit import WheelDynamicsFit
from wmr_drive.tools.identify.twin import twin_config


def _fit(tau_s: float, delay_s: float) -> WheelDynamicsFit:
    return WheelDynamicsFit(delay_s=delay_s, total_delay_s=delay_s + 0.01, time_constant_s=tau_s, gain=0.98,
                            fit_rms_rad_s=0.1, one_step_rms_rad_s=0.05, samples=500)


DYNAMICS = {"right": _fit(0.08123456, 0.0312345), "left": _fit(0.07, 0.0)}


def test_existing_sim_section_keeps_its_keys_and_gets_per_wheel_dynamics() -> None:
    doc = {"robot": {"wheel_radius_m": 0.1}, "sim": {"motor_time_constant_s": 0.02, "encoder_counts_per_rev": 4096}}
    twin = twin_config(doc, DYNAMICS)
    assert twin["sim"] == {
        "motor_time_constant_s": 0.02, "encoder_counts_per_rev": 4096,
        "right_motor_time_constant_s": 0.0812, "right_motor_delay_s": 0.0312,
        "left_motor_time_constant_s": 0.07, "left_motor_delay_s": 0.0,
    }
    assert twin["robot"] == {"wheel_radius_m": 0.1}
    assert doc["sim"] == {"motor_time_constant_s": 0.02, "encoder_counts_per_rev": 4096}  # input untouched


def test_a_real_robot_config_gets_a_sim_section_with_its_believed_radii() -> None:
    doc = {"robot": {"wheel_radius_m": 0.08, "right_radius_multiplier": 1.01}, "bus": {"interface": "socketcan"}}
    twin = twin_config(doc, {"left": DYNAMICS["left"]})
    assert twin["sim"] == {"right_wheel_radius_m": 0.0808, "left_wheel_radius_m": 0.08,
                           "left_motor_time_constant_s": 0.07, "left_motor_delay_s": 0.0}
    assert twin["bus"] == {"interface": "socketcan"}
    assert twin_config({}, {})["sim"] == {}


def test_unknown_wheel_is_refused() -> None:
    with pytest.raises(ValueError, match="right and left"):
        twin_config({}, {"middle": DYNAMICS["left"]})
