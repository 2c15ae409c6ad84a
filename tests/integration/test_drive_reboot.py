"""A drive that reboots while the robot tracks, for each drive family, in lock-step.

The emulated drive restarts as after a brown-out (sim_bus.faults.request_reboot): an ODrive
comes back IDLE with no error and pos_estimate from 0, a CiA 402 drive sends its boot-up
frame and comes back PRE-OPERATIONAL with its EDS defaults (no heartbeat producer, no PDO
mapping) and 0x6064 from 0, a RoboClaw counts from 0 with its serial timeout gone. Each one:
FAULT naming the drive and what showed the reboot, both wheels zero, the pose does not jump,
and reset configures that drive again and re-arms; then a trajectory drives.
"""

from __future__ import annotations

import math

import pytest

from tests.integration.link_rig import Rig, config

CASES = [
    ("sim", "pos_estimate restarted at 0"),
    ("sim-cia402", "boot-up frame"),
    ("sim-roboclaw", "encoder counts restarted at 0"),
]


def _distance(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    return math.hypot(b[0] - a[0], b[1] - a[1])


@pytest.mark.parametrize(("family", "sign"), CASES, ids=[c[0] for c in CASES])
def test_a_drive_rebooting_mid_run_faults_naming_it_keeps_the_pose_and_is_configured_again_on_reset(
    family: str, sign: str
) -> None:
    with Rig(config(family), faulty_can=False) as rig:
        rig.track()
        rig.run_until(3.0)
        assert rig.core.state == "TRACKING"
        odo0, truth0 = rig.core.odometry.pose, rig.robot.truth_pose
        t_reboot = rig.t_s
        rig.robot.faults.request_reboot("right")
        assert rig.run_until(t_reboot + 0.05, lambda: rig.core.state == "FAULT")
        assert rig.t_s - t_reboot <= 0.011, "not faulted in the cycle that saw the reboot"
        assert rig.core.fault == f"right drive rebooted ({sign})"
        sample = rig.core.latest_sample()
        assert sample is not None and (sample.right_cmd_rad_s, sample.left_cmd_rad_s) == (0.0, 0.0)
        assert rig.core.status().drives["right"]["rebooted"] == sign
        rig.run_until(t_reboot + 1.0)
        # No jump: the estimate moved no further than the robot did while it stopped (a few cm),
        # not by what the restarted position counter would put between two readings. A rebooted
        # CiA 402 drive sends no feedback until it is configured again: that wheel's last
        # centimetres are not seen; the others' feedback goes on and the estimate follows the truth.
        odo1, truth1 = rig.core.odometry.pose, rig.robot.truth_pose
        assert _distance(truth0, truth1) < 0.05
        assert _distance(odo0, odo1) < _distance(truth0, truth1) + 0.005
        assert abs(odo1[2] - odo0[2]) < abs(truth1[2] - truth0[2]) + 0.01
        if family != "sim-cia402":
            assert abs(_distance(odo0, odo1) - _distance(truth0, truth1)) < 0.005
            assert abs((odo1[2] - odo0[2]) - (truth1[2] - truth0[2])) < 0.01

        assert rig.reset(3.0) == {"ok": True, "state": "IDLE"}
        assert rig.core.status().drives["right"]["rebooted"] == ""
        _assert_configured_again(family, rig)
        rig.track()
        rig.run_until(rig.t_s + 1.0)
        assert rig.core.state == "TRACKING" and rig.core.fault is None
        odo2, truth2 = rig.core.odometry.pose, rig.robot.truth_pose
        assert _distance(truth1, truth2) > 0.05  # it drives again
        assert abs(_distance(odo1, odo2) - _distance(truth1, truth2)) < 0.005


def _assert_configured_again(family: str, rig: Rig) -> None:
    if family == "sim-cia402":
        right = rig.core.right
        assert right.counters["bring_ups"] == 2  # type: ignore[attr-defined]  # start-up, then the reset
        assert rig.robot.axes["right"].nmt_state == 5  # OPERATIONAL again, its PDOs mapped again
    elif family == "sim-roboclaw":
        (controller,) = rig.robot.controllers.values()
        assert controller.serial_timeout_s == pytest.approx(rig.cfg.drives.right.serial_timeout_s)  # type: ignore[union-attr]
    else:
        assert rig.robot.axes["right"].armed  # the emulated axis is in closed loop again
