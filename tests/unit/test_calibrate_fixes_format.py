"""`calibrate fixes` prints each sigma in its unit and in %, the unit of its acceptance thresholds."""

from __future__ import annotations

import dataclasses

from tests.unit.test_localization_log import fake_status
from wmr_drive.tools.calibrate.fixes import GuidedOptions, GuidedReport, format_guided
from wmr_drive.tools.calibrate.umbmark_formulas import Odometry


def _report() -> GuidedReport:
    status = dataclasses.replace(
        fake_status(), mode="fused", right_radius_multiplier=0.818, right_radius_multiplier_sigma=0.00123,
        left_radius_multiplier=1.001, left_radius_multiplier_sigma=0.0011, track_half_width_m=0.3296,
        track_half_width_sigma_m=0.0013, nis_per_dof_recent=1.02, accepted=370, rejected=2)
    return GuidedReport(status=status, loops=1, duration_s=76.0, accepted=True)


def test_the_sigmas_are_printed_in_percent_beside_the_thresholds() -> None:
    text = format_guided(_report(), Odometry(1.0, 1.0, 0.32), None, GuidedOptions())
    lines = text.splitlines()
    assert lines[1] == ("  right_radius_multiplier: configured 1.000000, estimated 0.818000 ± 0.001230 "
                        "(0.123 %, accepted below 0.30 %)")
    assert lines[2].endswith("± 0.001100 (0.110 %, accepted below 0.30 %)")
    # l_a: its sigma in metres and as a share of l_a, as its threshold (0.5 % of l_a) is
    assert lines[3] == ("  track_half_width_m: configured 0.320000, estimated 0.329600 ± 0.001300 m "
                        "(0.394 % of l_a, accepted below 0.50 %)")


def test_the_truth_column_and_the_yaml_snippet_are_unchanged() -> None:
    text = format_guided(_report(), Odometry(1.0, 1.0, 0.32), Odometry(0.09 / 0.11, 1.0, 0.3296))
    lines = text.splitlines()
    assert "(0.123 %)  (truth 0.818182, error -0.022 %)" in lines[1]  # without options: no threshold
    assert lines[-4:] == ["robot:  # paste into the robot config (or let the daemon load the state file)",
                          "  right_radius_multiplier: 0.818000", "  left_radius_multiplier: 1.001000",
                          "  track_half_width_m: 0.329600"]
