"""The simulated pose reference and the slip model through `simulate` (lock-step, the whole stack)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from wmr_drive.cli.app import simulate
from wmr_drive.config import load

REPO = Path(__file__).resolve().parents[2]
DIAGONAL: dict[str, Any] = {"kind": "line", "start": [0, 0], "end": [10, 10], "speed": 0.1}
FIXES = "sim.pose_fixes={rate_hz: 5, sigma_xy_m: 0.01, latency_s: 0.1, jitter_s: 0.02, phase_s: 0.003}"


def _simulate(tmp_path: Path, name: str, *overrides: str, seconds: float = 3.0) -> tuple[dict[str, Any], bytes]:
    cfg = load(REPO / "config" / "sim.yaml", list(overrides))
    log = tmp_path / f"{name}.csv"
    summary = simulate(cfg, DIAGONAL, seconds, log_path=str(log))
    return summary, log.read_bytes()


def test_simulated_fixes_reach_the_estimator_through_the_fix_queue(tmp_path: Path) -> None:
    summary, _ = _simulate(tmp_path, "fused", "localization.enabled=true", "sim.right_wheel_radius_m=0.09",
                           FIXES, seconds=40.0)
    loc = summary["localization"]
    # 5 Hz from t = 0.003 s, arriving 80-120 ms later: 200 fixes by 40 s, give or take the last one;
    # the first three (they agree) give the first pose and count as neither.
    assert 199 - 3 <= loc["fixes"]["accepted"] + loc["fixes"]["rejected"] <= 201 - 3
    assert loc["fixes"]["too_old"] == 0 and loc["mode"] == "fused"
    # The worn wheel (C_r = 0.818) learnt from the nominal, on ground truth's fixes alone.
    assert loc["right_radius_multiplier"] == pytest.approx(0.09 / 0.11, rel=0.01)
    assert loc["left_radius_multiplier"] == pytest.approx(1.0, rel=0.01)


def test_a_fix_source_never_disturbs_the_simulated_robot(tmp_path: Path) -> None:
    # Localization off: the fixes are queued and ignored; the run is byte for byte the same as
    # without a source (the source draws from its own random stream, not the plant's).
    _, plain = _simulate(tmp_path, "plain", "sim.slip_noise_m=2.5e-5", "sim.seed=4")
    _, with_fixes = _simulate(tmp_path, "fixes", "sim.slip_noise_m=2.5e-5", "sim.seed=4", FIXES)
    assert with_fixes == plain


def test_slip_noise_is_reproducible_per_seed_and_moves_only_the_truth(tmp_path: Path) -> None:
    _, quiet = _simulate(tmp_path, "quiet")
    _, a = _simulate(tmp_path, "a", "sim.slip_noise_m=1e-4", "sim.seed=1")
    _, a2 = _simulate(tmp_path, "a2", "sim.slip_noise_m=1e-4", "sim.seed=1")
    _, b = _simulate(tmp_path, "b", "sim.slip_noise_m=1e-4", "sim.seed=2")
    assert a == a2 and a != b and a != quiet
    # The encoders never see slip: odometry and commands are the quiet run's, only true_* differ.
    def columns(data: bytes, keep: bool) -> list[list[str]]:
        rows = [line.split(",") for line in data.decode().splitlines()]
        header = rows[0]
        picked = [i for i, h in enumerate(header) if h.startswith("true_") == keep]
        return [[r[i] for i in picked] for r in rows]

    assert columns(a, keep=False) == columns(quiet, keep=False)
    assert columns(a, keep=True) != columns(quiet, keep=True)


def test_a_slip_event_drifts_the_truth_while_odometry_sees_nothing(tmp_path: Path) -> None:
    event = "sim.faults.slip_events=[{wheel: right, start_s: 5, duration_s: 2, fraction: 0.3}]"
    quiet, _ = _simulate(tmp_path, "quiet", seconds=20.0)
    slipped, _ = _simulate(tmp_path, "slipped", event, seconds=20.0)
    assert (slipped["x_m"], slipped["y_m"]) == (quiet["x_m"], quiet["y_m"])
    assert slipped["odometry_vs_truth_m"] > 0.05 > quiet["odometry_vs_truth_m"]


def test_the_true_track_turns_the_robot_differently_from_the_believed_one(tmp_path: Path) -> None:
    circle: dict[str, Any] = {"kind": "circle", "radius": 1.0, "speed": 0.3}
    cfg_same = load(REPO / "config" / "sim.yaml", [])
    cfg_wide = load(REPO / "config" / "sim.yaml", ["sim.track_half_width_m=0.3296"])
    same = simulate(cfg_same, circle, 10.0)
    wide = simulate(cfg_wide, circle, 10.0)
    # The same wheel turns; a 3 % wider true track turns the robot 3 % less than odometry believes.
    assert wide["theta_rad"] == same["theta_rad"]
    assert wide["true_theta_rad"] == pytest.approx(same["true_theta_rad"] / 1.03, rel=2e-3)
