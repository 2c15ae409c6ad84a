"""The heading probe (core/localization/probe.py) after a loss with a heading-less source: the fit on
synthetic fix tracks, the estimator's probing, and the state machine driving it (stop and e-stop
win). Pure and seeded; the robot of test_localization_machine (worn right wheel, wheels that follow
the commands at once)."""

from __future__ import annotations

import math
import random

import pytest

from tests.unit.synthetic_drive import Drive, params
from tests.unit.test_localization_machine import Loop
from wmr_drive.core.angles import wrap_to_pi
from wmr_drive.core.localization import Estimator, PoseFix
from wmr_drive.core.localization.ekf import TH
from wmr_drive.core.localization.probe import Probe, ProbeFit, TrackPoint, fit_heading, probe_speed_m_s
from wmr_drive.core.state_machine import EStop, StartTrajectory, State, Stop
from wmr_drive.runtime.trajectory_specs import parse_trajectory


def _track(seed: int, n: int = 16, length_m: float = 0.3, true_heading: float = 1.2, wrong_by: float = -1.5,
           turn_rad: float = 0.0, std_m: float = 0.01) -> list[TrackPoint]:
    """Fixes along a (possibly curving) true track; the encoders' track is the same shape rotated by wrong_by."""
    rng = random.Random(seed)
    points = []
    x = y = px = py = 0.0
    step = length_m / (n - 1)
    for i in range(n):
        th = true_heading + turn_rad * i / (n - 1)
        if i:
            x, y = x + step * math.cos(th), y + step * math.sin(th)
            px, py = px + step * math.cos(th + wrong_by), py + step * math.sin(th + wrong_by)
        points.append(TrackPoint(0.2 * i, 3.0 + x + rng.gauss(0, std_m), -1.0 + y + rng.gauss(0, std_m), std_m,
                                 px, py, th + wrong_by))
    return points


@pytest.mark.parametrize("turn_rad", [0.0, 0.1])
def test_the_heading_comes_from_the_fix_track_minus_the_encoders_own_turn(turn_rad: float) -> None:
    errors = []
    for seed in range(20):
        fit = fit_heading(_track(seed, turn_rad=turn_rad), (0.0, 0.0), 0.15)
        assert isinstance(fit, ProbeFit) and fit.fixes_used == 16
        errors.append(wrap_to_pi(fit.correction_rad - 1.5))
        assert fit.sigma_rad == pytest.approx(math.sqrt(2.0) * 0.01 / fit.track_m)
        assert fit.track_m == pytest.approx(0.3, abs=0.05)  # the extent of noisy fixes
    assert max(abs(e) for e in errors) < 3.0 * math.sqrt(2.0) * 0.01 / 0.3  # within 3 of its sigmas
    assert abs(sum(errors) / len(errors)) < 0.02  # unbiased
    assert any(abs(e) > 1e-3 for e in errors)  # the noise is there: not a hard-coded answer


def test_the_corrected_pose_is_the_fixes_end_with_the_true_heading() -> None:
    points = _track(0, std_m=0.002)
    fit = fit_heading(points, (0.0, 0.0), 0.15)
    assert isinstance(fit, ProbeFit)
    last = points[-1]
    x, y, th = fit.pose(last.pred_x_m, last.pred_y_m, last.pred_theta_rad)
    assert math.hypot(x - last.fix_x_m, y - last.fix_y_m) < 0.006
    assert wrap_to_pi(th - 1.2) == pytest.approx(0.0, abs=0.03)


def test_too_few_fixes_or_a_track_too_short_give_no_heading() -> None:
    assert fit_heading(_track(1)[:2], (0.0, 0.0), 0.15) == "probe failed: 2 fixes during the probe (< 3)"
    short = fit_heading(_track(1, length_m=0.05), (0.0, 0.0), 0.15)
    assert isinstance(short, str) and short.startswith("probe failed: fix track 0.0")


def test_one_outlier_is_dropped() -> None:
    points = _track(2)
    bad = points[7]
    points[7] = TrackPoint(bad.t_s, bad.fix_x_m + 0.5, bad.fix_y_m, bad.std_xy_m, bad.pred_x_m, bad.pred_y_m,
                           bad.pred_theta_rad)
    fit = fit_heading(points, (0.0, 0.0), 0.15)
    assert isinstance(fit, ProbeFit) and fit.fixes_used == 15
    assert abs(wrap_to_pi(fit.correction_rad - 1.5)) < 0.1


def test_the_speed_profile_stays_within_the_limits_and_ends_at_rest() -> None:
    probe = Probe(0.3, 0.1, start_travel_m=2.0)
    travel, v_prev, speeds = 2.0, 0.0, []
    for k in range(600):
        v = probe.speed(k * 0.01, travel, 0.5, 0.08)
        assert 0.0 <= v <= 0.08 and v - v_prev <= 0.5 * 0.01 + 1e-12
        travel += v * 0.01
        v_prev = v
        speeds.append(v)
    assert probe.done_s is not None and speeds[-1] == 0.0
    assert travel - 2.0 == pytest.approx(0.3, abs=0.002)
    assert probe_speed_m_s(-0.01, 1.0, 0.1, 0.5) == 0.0


def _lost_and_turned(est: Estimator, drive: Drive, *, std_theta: float | None = None) -> list[str]:
    """Fused on a straight line, then the robot is carried 0.7 m aside and turned by 90 deg: lost, then
    fixes of the standing robot (heading-less unless std_theta)."""
    outcomes = _run(est, drive, 20.0, drive_probe=False, speed=0.1)
    drive.x_m, drive.y_m, drive.theta_rad = drive.x_m + 0.5, drive.y_m - 0.5, drive.theta_rad + math.pi / 2
    outcomes += _run(est, drive, 3.0, drive_probe=False, std_theta=std_theta)
    return outcomes


def _run(est: Estimator, drive: Drive, duration_s: float, *, drive_probe: bool = True, speed: float = 0.0,
         std_theta: float | None = None, fixes: bool = True) -> list[str]:
    """Ticks of 10 ms; fixes every 0.2 s delivered 0.1 s late; the probe driven when asked."""
    if not len(est.history):
        est.predict(drive.t_s, 0.0, 0.0)
    pending: list[tuple[float, PoseFix]] = []
    outcomes: list[str] = []
    for k in range(round(duration_s / 0.01)):
        v = speed
        if drive_probe and est.probe is not None:
            v = est.probe.speed(drive.t_s, est.dist_m, 0.5, 1.5)
        u_r, u_l = drive.step(v, 0.0)
        est.predict(drive.t_s, u_r, u_l)
        if fixes and k % 20 == 19:
            pending.append((drive.t_s + 0.1, drive.fix(std_theta_rad=std_theta)))
        while pending and pending[0][0] <= drive.t_s + 1e-9:
            outcomes.append(est.apply_fix(pending.pop(0)[1]))
        finished = est.tick_probe(drive.t_s)
        if finished is not None:
            outcomes.append(finished)
    return outcomes


def test_a_heading_less_reacquisition_probes_and_takes_the_heading_from_the_track() -> None:
    est, drive = Estimator(params(), (0.0, 0.0, 0.0)), Drive(seed=11)
    outcomes = _lost_and_turned(est, drive)
    assert "rejected" in outcomes and "probing" in outcomes and "reacquired" not in outcomes
    assert est.lost and est.probe is not None and est.mode(drive.t_s) == "lost"
    assert abs(wrap_to_pi(est.x[TH] - drive.theta_rad)) > 1.4  # the filter still believes the old heading
    outcomes = _run(est, drive, 6.0)
    assert outcomes.count("reacquired") == 1 and est.probe is None and not est.lost
    assert est.counters["probes"] == 1 and est.counters["probe_failures"] == 0
    sigma_th = est.sigma(TH)
    assert sigma_th == pytest.approx(math.sqrt(2.0) * 0.01 / 0.3, rel=0.4)
    assert abs(wrap_to_pi(est.x[TH] - drive.theta_rad)) < 3.0 * sigma_th
    assert math.hypot(est.x[0] - drive.x_m, est.x[1] - drive.y_m) < 0.03
    after = _run(est, drive, 10.0, speed=0.1)  # and it tracks on: no more rejections
    assert set(after) == {"accepted"} and est.mode(drive.t_s) == "fused"


def test_fixes_with_heading_reacquire_without_a_probe() -> None:
    est, drive = Estimator(params(), (0.0, 0.0, 0.0)), Drive(seed=12)
    outcomes = _lost_and_turned(est, drive, std_theta=0.02)
    assert "reacquired" in outcomes and "probing" not in outcomes and est.counters["probes"] == 0
    assert abs(wrap_to_pi(est.x[TH] - drive.theta_rad)) < 0.05


def test_too_few_fixes_during_the_probe_hold_lost_and_say_why() -> None:
    est, drive = Estimator(params(), (0.0, 0.0, 0.0)), Drive(seed=13)
    _lost_and_turned(est, drive)
    assert est.probe is not None
    outcomes = _run(est, drive, 5.0, fixes=False)  # the source goes quiet during the probe
    assert outcomes == ["probe_failed"] and est.lost and est.probe is None
    assert est.lost_reason is not None and est.lost_reason.endswith("fixes during the probe (< 3)")
    assert est.counters["probe_failures"] == 1
    assert _run(est, drive, 0.4, drive_probe=False) == ["reacquiring"]  # new agreeing fixes are needed first


def _probing_loop(probe_distance_m: float = 0.3) -> Loop:
    """The machine's loop, fused for 25 s on the diagonal, then the robot is carried 0.7 m and turned by
    90 deg: ten rejections (lost, held), then three agreeing heading-less fixes."""
    loop = Loop(seed=5, probe_distance_m=probe_distance_m)
    loop.track(25.0)
    x, y, th = loop.truth
    loop.truth = [x + 0.5, y - 0.5, th + math.pi / 2]
    loop.track(2.0)
    assert loop.machine.localizer is not None and loop.machine.localizer.mode == "lost"
    loop.track(0.8)
    return loop


def test_the_machine_drives_the_probe_then_resumes_and_the_true_robot_returns_to_the_line() -> None:
    loop = _probing_loop()
    loc = loop.machine.localizer
    assert loc is not None and loc.estimator.probe is not None
    held_ref = (loop.samples[-1].x_ref_m, loop.samples[-1].y_ref_m)
    start = list(loop.truth)
    loop.track(1.0)
    status = loop.samples[-1].localization
    assert status is not None and status.mode == "lost" and status.probing and status.lost_reason is not None
    assert (loop.samples[-1].x_ref_m, loop.samples[-1].y_ref_m) == held_ref  # the trajectory waits
    v = [loop.machine.geometry.forward(s.right_cmd_rad_s, s.left_cmd_rad_s)[0] for s in loop.samples[-100:]]
    assert max(v) <= 0.1 + 1e-6 and min(v) > 0.0  # forward, at most probe_speed_m_s
    loop.track(5.0)
    status = loop.samples[-1].localization
    assert status is not None and not status.probing and status.probes == 1 and status.reacquired == 1
    moved = math.hypot(loop.truth[0] - start[0], loop.truth[1] - start[1])
    assert moved > 0.25  # the probe itself, then the resumed trajectory
    loop.track(40.0)
    status = loop.samples[-1].localization
    assert status is not None and status.mode == "fused" and status.reacquired == 1 and status.probes == 1
    assert abs(loop.true_cross_track_m()) < 0.02  # judged on the truth


def test_without_the_probe_the_turned_robot_resumes_on_the_wrong_heading_and_is_lost_again() -> None:
    loop = _probing_loop(probe_distance_m=0.0)
    loop.track(45.0)
    status = loop.samples[-1].localization
    assert status is not None and status.probes == 0 and status.reacquired >= 2  # the loop the probe breaks
    assert status.rejected > 30


def test_a_new_trajectory_during_the_probe_starts_after_it() -> None:
    loop = _probing_loop()
    loop.track(0.5)
    loc = loop.machine.localizer
    assert loc is not None
    probe = loc.estimator.probe
    assert probe is not None and probe.drive_since_s is not None
    loop.step(StartTrajectory(parse_trajectory({"kind": "line", "start": [3, 3], "end": [6, 6], "speed": 0.1})))
    assert loop.machine.state == State.TRACKING and loc.estimator.probe is probe  # the same probe drives on
    loop.track(4.0)
    status = loop.samples[-1].localization
    assert status is not None and not status.probing and status.probes == 1 and status.reacquired == 1
    traj = loop.machine.trajectory
    progress = loop.machine.trajectory_progress()
    assert traj is not None and progress is not None and progress[0] == "line"
    assert 0.0 < progress[1] * traj.duration_s < 2.0  # its clock ran only once the probe had ended


@pytest.mark.parametrize("command", [Stop(), EStop()])
def test_stop_and_estop_win_over_the_probe(command: object) -> None:
    loop = _probing_loop()
    loop.track(0.5)
    assert loop.machine.localizer is not None and loop.machine.localizer.estimator.probe is not None
    loop.step(command)
    for _ in range(300):
        loop.step()
    machine = loop.machine
    assert machine.state == (State.IDLE if isinstance(command, Stop) else State.ESTOP)
    assert all(s.right_cmd_rad_s == 0.0 and s.left_cmd_rad_s == 0.0 for s in loop.samples[-200:])
    status = loop.samples[-1].localization
    assert status is not None and status.mode == "lost"  # never resumed on a guessed heading
    assert status.probes >= 1 and status.probe_failures == 1 and status.reacquired == 0
