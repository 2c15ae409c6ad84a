"""The runtime and client side of localization: fix ingestion and stamps, the state file, the views
(status.localization, cmd/calibration, the YAML snippet, the monitor line), the fix payload schema."""

from __future__ import annotations

import json
import math
from pathlib import Path

import msgspec
import pytest
import yaml

from tests.unit.synthetic_drive import params as loc_params
from wmr_drive.cli.monitor import calibration_line, render
from wmr_drive.cli.send import calibration_yaml
from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.core.localization import LocalizationStatus
from wmr_drive.core.state_machine_types import CommandError
from wmr_drive.runtime.calibration_store import (
    CalibrationFileError,
    CalibrationSaver,
    default_state_file,
    load_calibration,
    prior_from_record,
    record_from_status,
    save_calibration,
)
from wmr_drive.runtime.fixes import fix_from_message
from wmr_drive.runtime.localization_view import calibration_reply, status_dict
from wmr_drive.telemetry import schema

CONFIGURED = DiffDriveGeometry(0.11, 0.32)


def _status(**overrides: object) -> LocalizationStatus:
    base = dict(
        mode="fused", source="fused", right_radius_multiplier=0.8183, right_radius_multiplier_sigma=0.0019,
        left_radius_multiplier=0.9993, left_radius_multiplier_sigma=0.0022, track_half_width_m=0.3291,
        track_half_width_sigma_m=0.0138, applied_right_radius_multiplier=0.92, applied_left_radius_multiplier=0.9993,
        applied_track_half_width_m=0.32, nis_per_dof=1.2, nis_per_dof_recent=0.97, accepted=297, rejected=1,
        too_old=2, out_of_range=0, clamped=0, reacquired=0, guard_holds=3, failed=0, last_fix_age_s=0.15,
        distance_m=6.0, distance_since_fix_m=0.01,
    )
    base.update(overrides)
    return LocalizationStatus(**base)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------- fix ingestion
def test_a_capture_stamp_in_unix_time_lands_on_the_loop_clock() -> None:
    fix = fix_from_message(loc_params(), lambda: 100.0, lambda: 1.7e9, x_m=1.0, y_m=2.0, t_capture_unix_s=1.7e9 - 0.2)
    assert fix.t_capture_s == pytest.approx(99.8)
    assert (fix.std_xy_m, fix.theta_rad, fix.std_theta_rad) == (0.01, None, None)


def test_no_stamp_means_arrival_minus_the_configured_latency() -> None:
    fix = fix_from_message(loc_params(latency_s=0.12), lambda: 100.0, lambda: 0.0, x_m=1.0, y_m=2.0)
    assert fix.t_capture_s == pytest.approx(99.88)


def test_a_heading_is_used_only_with_a_sigma() -> None:
    p = loc_params()
    assert fix_from_message(p, lambda: 0.0, lambda: 0.0, x_m=0.0, y_m=0.0, theta_rad=0.3).theta_rad is None
    with_std = fix_from_message(p, lambda: 0.0, lambda: 0.0, x_m=0.0, y_m=0.0, theta_rad=0.3, std_theta_rad=0.02)
    assert (with_std.theta_rad, with_std.std_theta_rad) == (0.3, 0.02)
    default = fix_from_message(loc_params(default_std_theta_rad=0.05), lambda: 0.0, lambda: 0.0, x_m=0.0, y_m=0.0,
                               theta_rad=0.3)
    assert (default.theta_rad, default.std_theta_rad) == (0.3, 0.05)


@pytest.mark.parametrize(("fields", "reason"), [
    ({"t_capture_unix_s": 1.7e9 + 1.0}, "future"),
    ({"x_m": math.nan}, "finite"),
    ({"std_xy_m": 0.0}, "std_xy_m"),
    ({"std_theta_rad": -1.0}, "std_theta_rad"),
    ({"y_m": 2.0e6}, "within"),
])
def test_bad_fixes_are_refused_with_the_reason(fields: dict[str, float], reason: str) -> None:
    message = {"x_m": 1.0, "y_m": 2.0, **fields}
    with pytest.raises(CommandError, match=reason):
        fix_from_message(loc_params(), lambda: 100.0, lambda: 1.7e9, **message)  # type: ignore[arg-type]


@pytest.mark.parametrize("payload", [
    b'{"x_m": 1, "y_m": 2, "colour": "red"}', b'{"x_m": 1}', b'{"x_m": NaN, "y_m": 2}', b'{"x_m": 1, "y_m": 1e300}',
    b'{"x_m": 1, "y_m": 2, "t_capture_s": -5}', b'{"x_m": 1, "y_m": 2, "std_xy_m": 0}', b"[1, 2]",
])
def test_the_fix_payload_schema_rejects_unknown_fields_and_bad_numbers(payload: bytes) -> None:
    with pytest.raises(schema.RejectedCommand):
        schema.decode_command(payload, schema.FixMessage)


def test_the_fix_payload_schema_takes_the_issue_fields() -> None:
    fix = schema.decode_command(b'{"x_m": 1.5, "y_m": -2, "theta_rad": 0.1, "t_capture_s": 1.7e9, "std_xy_m": 0.01,'
                                b' "std_theta_rad": 0.02, "source": "mocap"}', schema.FixMessage)
    assert (fix.x_m, fix.y_m, fix.theta_rad, fix.source) == (1.5, -2.0, 0.1, "mocap")


# ---------------------------------------------------------------------------- the state file
def test_default_state_file_follows_systemd_then_xdg_then_home() -> None:
    assert default_state_file("r1", {"STATE_DIRECTORY": "/var/lib/wmr-drive", "HOME": "/h"}) == \
        Path("/var/lib/wmr-drive/r1/calibration.json")
    assert default_state_file("r1", {"XDG_STATE_HOME": "/x", "HOME": "/h"}) == Path("/x/wmr-drive/r1/calibration.json")
    assert default_state_file("r1", {"HOME": "/h"}) == Path("/h/.local/state/wmr-drive/r1/calibration.json")


def test_a_saved_record_loads_back_and_becomes_an_inflated_prior(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "calibration.json"
    record = record_from_status(_status(), "r1", 0.11, wall_now_s=1000.0)
    save_calibration(path, record)
    loaded = load_calibration(path)
    assert loaded == record and loaded.last_fix_unix_s == pytest.approx(999.85)
    prior = prior_from_record(loaded, 0.11, 0.32, inflation=2.0, min_sigma_fraction=0.01)
    assert prior.right_radius_multiplier == 0.8183
    assert prior.right_radius_multiplier_sigma == 0.01  # 2 x 0.19 % is below the 1 % floor
    assert prior.track_half_width_sigma_m == pytest.approx(2 * 0.0138)
    with pytest.raises(CalibrationFileError, match="wheel_radius_m"):
        prior_from_record(loaded, 0.12, 0.32, 2.0, 0.01)
    assert load_calibration(tmp_path / "missing.json") is None


@pytest.mark.parametrize("text", ["{", '{"version": 1}', json.dumps({"unknown": 1})])
def test_a_bad_state_file_is_an_error_not_a_crash(tmp_path: Path, text: str) -> None:
    path = tmp_path / "calibration.json"
    path.write_text(text)
    with pytest.raises(CalibrationFileError):
        load_calibration(path)


def test_the_saver_writes_only_once_a_fix_was_accepted_and_survives_an_unwritable_path(tmp_path: Path) -> None:
    latest: list[LocalizationStatus | None] = [None]
    saver = CalibrationSaver(tmp_path / "c.json", 300.0, "r1", 0.11, lambda: latest[0], lambda: 5.0)
    assert not saver.save_now()
    latest[0] = _status(accepted=0)
    assert not saver.save_now() and not (tmp_path / "c.json").exists()
    latest[0] = _status()
    saver.start()
    saver.stop()  # saves once more on stop
    assert saver.saves == 1 and load_calibration(tmp_path / "c.json") is not None
    (tmp_path / "file").write_text("")
    broken = CalibrationSaver(tmp_path / "file" / "c.json", 300.0, "r1", 0.11, lambda: _status())
    assert not broken.save_now() and broken.last_error is not None


# ---------------------------------------------------------------------------- views
def test_status_puts_configured_estimated_and_applied_side_by_side() -> None:
    view = status_dict(_status(nis_per_dof=math.nan), CONFIGURED, loc_params())
    msgspec.json.encode(view)  # JSON-able (no NaN: unknown is null)
    assert view["nis_per_dof"] is None
    row = view["geometry"]["right_radius_multiplier"]
    assert row == {"configured": 1.0, "estimated": 0.8183, "sigma": 0.0019, "applied": 0.92, "converged": True}
    assert view["geometry"]["track_half_width_m"]["converged"] is False  # 4.3 % > 2 %
    assert view["fixes"] == {"accepted": 297, "rejected": 1, "too_old": 2, "out_of_range": 0, "before_start": 0}
    assert (view["mode"], view["source"], view["last_fix_age_s"]) == ("fused", "fused", 0.15)


def test_send_calibration_prints_a_snippet_that_keeps_unconverged_values_configured() -> None:
    reply = json.loads(json.dumps(calibration_reply(_status(), CONFIGURED, loc_params())))
    text = calibration_yaml(reply, "wmr/r1/cmd/calibration")
    assert yaml.safe_load(text) == {"robot": {"right_radius_multiplier": 0.8183, "left_radius_multiplier": 0.9993,
                                              "track_half_width_m": 0.32}}
    assert "not converged" in text
    assert "no estimate" in calibration_yaml(calibration_reply(None, CONFIGURED, loc_params()), "k")


def test_monitor_shows_the_calibration_line() -> None:
    loc = status_dict(_status(), CONFIGURED, loc_params())
    line = calibration_line(loc)
    assert "C_r 0.8183±0.0019 (cfg 1.0000)" in line and "fused" in line and "fixes 297/1/2" in line
    robots = [{"id": "r1", "alive": True, "status": {"state": "TRACKING", "localization": loc}, "pose": {},
               "errors": {}}]
    assert "calib" in render(robots, 0.0)
    robots[0]["status"] = {"state": "IDLE"}
    assert "calib" not in render(robots, 0.0)
