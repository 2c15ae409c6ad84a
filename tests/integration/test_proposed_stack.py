"""Issue 16 through the full stack (`simulate`: daemon loop, ODrive driver, CAN frames, emulated
ODrives, plant): the shipped proposed controller, speed-profiled references, cmd/stop.

config/sim.yaml as shipped (proposed, feed-forward, Kn = 0.4, 0.5 m/s² profiles, 20 ms motor lag,
4096-count encoders), or with ideal actuators. The long runs (whole trajectories through their
stop) are marked `acceptance` and run with WMR_DRIVE_ACCEPTANCE=1 (`make acceptance`).
"""

from __future__ import annotations

import csv
import math
import os
import uuid
from concurrent.futures import Future
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from wmr_drive.cli.app import simulate
from wmr_drive.config import Config, load
from wmr_drive.core.state_machine import StartTrajectory, Stop

REPO = Path(__file__).resolve().parents[2]
SIM_YAML = REPO / "config" / "sim.yaml"
DIAGONAL = {"kind": "line", "start": [0, 0], "end": [10, 10], "speed": 0.1}
SQUARE = {"kind": "waypoints", "points": [[0, 0], [2, 0], [2, 2], [0, 2], [0, 0]], "speed": 0.1}
IDEAL = ("sim.motor_time_constant_s=0", "sim.encoder_counts_per_rev=0")
PAPER_C = ("control.compensator=literal", "control.gains={Kn: 0}", "control.feedforward=false")
WHEEL_ACCEL_LIMIT_RAD_S2 = 100.0  # config/sim.yaml
acceptance = pytest.mark.skipif(os.environ.get("WMR_DRIVE_ACCEPTANCE") != "1",
                                reason="long acceptance run: set WMR_DRIVE_ACCEPTANCE=1 (make acceptance)")


def _run(tmp_path: Path, trajectory: dict[str, Any], duration_s: float, *overrides: str,
         on_cycle: Any = None) -> dict[str, np.ndarray]:
    cfg: Config = load(SIM_YAML, list(overrides))
    log = tmp_path / f"run-{uuid.uuid4().hex[:6]}.csv"
    summary = simulate(cfg, trajectory, duration_s, log_path=str(log), on_cycle=on_cycle)
    assert summary["fault"] is None, summary
    with log.open() as fh:
        rows = list(csv.DictReader(fh))
    cols = {k: np.array([float(r[k]) for r in rows]) for k in rows[0] if k != "state"}
    cols["state"] = np.array([r["state"] for r in rows])
    th, dx, dy = cols["true_theta_rad"], cols["x_ref_m"] - cols["true_x_m"], cols["y_ref_m"] - cols["true_y_m"]
    cols["truth_along_m"] = np.cos(th) * dx + np.sin(th) * dy
    cols["truth_cross_m"] = -np.sin(th) * dx + np.cos(th) * dy
    return cols


def _converged_s(log: dict[str, np.ndarray], threshold_m: float = 0.01) -> float:
    t0 = log["t_s"][np.flatnonzero(log["state"] == "TRACKING")[0]]
    outside = np.flatnonzero(log["distance_m"] > threshold_m)
    return 0.0 if len(outside) == 0 else float(log["t_s"][outside[-1] + 1] - t0)


def _worst(log: dict[str, np.ndarray], window: np.ndarray) -> float:
    """Largest |along| or |cross| error [m], of the odometry and of the truth, over `window`."""
    return max(float(np.abs(log[c][window]).max())
               for c in ("along_track_m", "cross_track_m", "truth_along_m", "truth_cross_m"))


def _steady_window(log: dict[str, np.ndarray]) -> np.ndarray:
    """The last 20 % of the motion window (the reference moving), its stopping ramp included."""
    moving = np.flatnonzero((log["v_ref_m_s"] != 0) | (log["omega_ref_rad_s"] != 0))
    start, end = moving[0], moving[-1] + 1
    return np.arange(end - round(0.2 * (end - start)), end)


# ------------------------------------------------------------------ quick: part of `make test`
@pytest.mark.parametrize(("overrides", "bound_m"), [(IDEAL, 1e-3), ((), 2e-3)], ids=["ideal", "sim-yaml"])
def test_from_heading_zero_on_the_diagonal_it_converges_within_10_s(tmp_path: Path, overrides: tuple[str, ...],
                                                                    bound_m: float) -> None:
    log = _run(tmp_path, DIAGONAL, 40.0, *overrides)
    assert _converged_s(log) < 10.0
    late = np.flatnonzero(log["t_s"] >= 32.0)  # the last 20 % of these 40 s, while cruising
    assert _worst(log, late) < bound_m


def test_the_literal_configuration_still_fails_as_the_paper_does(tmp_path: Path) -> None:
    log = _run(tmp_path, DIAGONAL, 40.0, *IDEAL, *PAPER_C)
    assert abs(log["theta_rad"][-1]) < 0.05  # dragged back to theta_0 = 0
    assert abs(log["heading_err_rad"][-1] - math.pi / 4) < 0.05
    assert abs(log["cross_track_m"][-1]) > 1.0  # driving along x while the line goes up at 45 degrees


def test_a_profiled_circle_at_0_3_m_s_starts_and_stops_without_a_spike_or_clipping(tmp_path: Path) -> None:
    log = _run(tmp_path, {"kind": "circle", "radius": 1.0, "speed": 0.3}, 25.0)
    v_ref = log["v_ref_m_s"]
    assert v_ref.max() == pytest.approx(0.3)
    assert np.abs(np.diff(v_ref)).max() <= 0.5 * 0.01 + 1e-12  # no speed step: at most accel * dt a cycle
    cmd = np.c_[log["right_cmd_rad_s"], log["left_cmd_rad_s"]]
    # Wheel accelerations stay far below the limiter's 100 rad/s^2: it never clips a start or stop.
    assert np.abs(np.diff(cmd, axis=0)).max() / 0.01 < 0.2 * WHEEL_ACCEL_LIMIT_RAD_S2
    # The 1 cm spike at the stop is gone; what is left is the 20 ms motor lag (~ v tau = 6 mm scale).
    stop = np.flatnonzero(log["t_s"] >= 20.0)
    assert float(log["distance_m"][stop].max()) < 5e-3
    assert log["v_ref_m_s"][-1] == 0.0


def test_cmd_stop_decelerates_along_the_path_at_accel_then_idles(tmp_path: Path) -> None:
    replies: list[Future[dict[str, Any]]] = []

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        if round(t_s * 100) == 500:
            replies.append(core.submit(Stop()))

    log = _run(tmp_path, DIAGONAL, 8.0, *IDEAL, "sim.start_pose=[0, 0, 0.7853981633974483]", on_cycle=on_cycle)
    reply = replies[0].result(timeout=0)
    assert reply["ok"] is True and reply["stop_s"] == pytest.approx(0.2, abs=0.011)  # 0.1 m/s at 0.5 m/s^2
    after = np.flatnonzero(log["t_s"] > 5.0)
    v_ref = log["v_ref_m_s"][after]
    assert np.abs(np.diff(log["v_ref_m_s"])).max() <= 0.5 * 0.01 + 1e-12
    # Applied in the next cycle (t = 5.01 s, still 0.1 m/s), then down at 0.5 m/s^2: no step.
    assert v_ref[0] == pytest.approx(0.1) and v_ref[1] == pytest.approx(0.1 - 0.005) and v_ref[25:].max() == 0.0
    assert log["state"][-1] == "IDLE"
    # At rest on the line, 5 mm past where the stop came (v^2 / (2 a)), never past the reference.
    end = np.array([log["true_x_m"][-1], log["true_y_m"][-1]])
    assert abs(end[1] - end[0]) / math.sqrt(2) < 1e-3  # on the diagonal
    i_stop = after[0] - 1
    ref_at_stop = np.array([log["x_ref_m"][i_stop], log["y_ref_m"][i_stop]])
    assert float(np.hypot(*(end - ref_at_stop))) < 0.012
    cmd = np.c_[log["right_cmd_rad_s"], log["left_cmd_rad_s"]]
    assert np.abs(np.diff(cmd[after[0] - 1:], axis=0)).max() / 0.01 < 0.2 * WHEEL_ACCEL_LIMIT_RAD_S2


def test_the_trajectory_reply_reports_the_duration_of_the_whole_profile(tmp_path: Path) -> None:
    replies: list[Future[dict[str, Any]]] = []

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        if round(t_s * 100) == 100:  # at rest, holding
            line = {"kind": "line", "end": [1.0, 0.0], "speed": 0.2}
            replies.append(core.submit(StartTrajectory(core.validate_trajectory(line))))
        if round(t_s * 100) == 700:  # at rest again at (1, 0)
            corner = {"kind": "waypoints", "points": [[1, 0], [1, 1], [0, 1]], "speed": 0.1, "accel": 0.25}
            replies.append(core.submit(StartTrajectory(core.validate_trajectory(corner))))

    _run(tmp_path, {"kind": "hold"}, 7.5, *IDEAL, on_cycle=on_cycle)
    first, second = (f.result(timeout=0) for f in replies)
    assert first["kind"] == "line" and first["duration_s"] == pytest.approx(1.0 / 0.2 + 0.2 / 0.5)  # with ramps
    # Two 1 m runs at 0.1 m/s with 0.25 m/s^2 ramps, and a quarter turn on the spot between them at
    # accel / l_a = 0.78 rad/s^2 (a triangle: 6 rad/s is never reached).
    run_s, turn_s = 1.0 / 0.1 + 0.1 / 0.25, 2 * math.sqrt((math.pi / 2) / (0.25 / 0.32))
    assert second["kind"] == "waypoints" and second["duration_s"] == pytest.approx(2 * run_s + turn_s, rel=1e-6)


def test_cmd_stop_in_teleop_decelerates_the_current_arc(tmp_path: Path) -> None:
    replies: list[Future[dict[str, Any]]] = []

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        n = round(t_s * 100)
        if 100 <= n < 300 and n % 10 == 0:
            core.set_cmd_vel(0.3, 0.3)
        if n == 300:
            replies.append(core.submit(Stop()))

    log = _run(tmp_path, {"kind": "hold"}, 5.0, *IDEAL, on_cycle=on_cycle)
    assert replies[0].result(timeout=0)["stop_s"] == pytest.approx(0.6, abs=0.05)  # 0.3 m/s at 0.5 m/s^2
    assert log["state"][-1] == "IDLE"
    moving = np.flatnonzero(log["state"] == "TRACKING")
    assert len(moving) and log["v_ref_m_s"][moving].max() <= 0.31


# ------------------------------------------------------------------ acceptance: long runs
CASES = {
    "diagonal": (DIAGONAL, 150.0),
    "circle-ccw": ({"kind": "circle", "radius": 1.0, "speed": 0.1, "direction": "ccw"}, 70.0),
    "circle-cw": ({"kind": "circle", "radius": 1.0, "speed": 0.1, "direction": "cw"}, 70.0),
    "square": (SQUARE, 95.0),
}


@acceptance
@pytest.mark.acceptance
@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize(("overrides", "bound_m"), [(IDEAL, 1e-3), ((), 2e-3)], ids=["ideal", "sim-yaml"])
def test_acceptance_steady_errors_and_convergence_over_the_whole_trajectory(
    tmp_path: Path, case: str, overrides: tuple[str, ...], bound_m: float
) -> None:
    trajectory, duration = CASES[case]
    log = _run(tmp_path, trajectory, duration, *overrides)
    assert log["v_ref_m_s"][-1] == 0.0 and log["omega_ref_rad_s"][-1] == 0.0  # ran through its stop
    assert _converged_s(log) < 10.0
    assert _worst(log, _steady_window(log)) < bound_m
    rest = np.flatnonzero(np.arange(len(log["t_s"])) > _steady_window(log)[-1])
    assert _worst(log, rest) < bound_m  # and at rest after it


@acceptance
@pytest.mark.acceptance
def test_acceptance_the_literal_configuration_reproduces_the_paper_s_failure_on_the_whole_diagonal(
    tmp_path: Path,
) -> None:
    log = _run(tmp_path, DIAGONAL, 150.0, *IDEAL, *PAPER_C)
    assert abs(log["heading_err_rad"][-1] - math.pi / 4) < 0.01  # the paper's "uniform" orientation error
    assert math.hypot(log["x_ref_m"][-1] - log["true_x_m"][-1], log["y_ref_m"][-1] - log["true_y_m"][-1]) > 9.0
