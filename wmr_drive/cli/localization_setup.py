"""Composition of the localization (issue 14): config + state file -> core parameters; CSV columns; summary.

Only the composition root reads the `localization` section and the state file; the core gets a
`LocalizationParams` (None when `localization.enabled` is false: then nothing here changes what
the daemon does or writes).
"""

from __future__ import annotations

import logging
import math
from contextlib import ExitStack
from pathlib import Path
from typing import Any

from wmr_drive.config import Config
from wmr_drive.core.localization import LocalizationParams, LocalizationStatus, Prior
from wmr_drive.core.samples import CycleSample
from wmr_drive.runtime.calibration_store import (
    CalibrationFileError,
    CalibrationSaver,
    default_state_file,
    load_calibration,
    prior_from_record,
)
from wmr_drive.runtime.control import ControlCore

__all__ = [
    "LOCALIZATION_CSV_COLUMNS",
    "csv_extra",
    "finish_simulation",
    "load_prior",
    "localization_params_from",
    "localization_summary",
    "run_prior",
    "saver_for",
    "simulation_state",
    "start_saver",
    "state_file_path",
    "warn_without_fix_input",
]

log = logging.getLogger("wmr_drive")

# Appended to the run CSV only when localization is on (the columns of today stay as they are).
LOCALIZATION_CSV_COLUMNS = (
    "right_radius_multiplier_est", "left_radius_multiplier_est", "track_half_width_est_m", "localization_mode",
    "odom_x_m", "odom_y_m", "odom_theta_rad",
)


def state_file_path(cfg: Config) -> Path:
    """`localization.state_file`, or the default under the state directory (see calibration_store)."""
    configured = cfg.localization.state_file
    return Path(configured).expanduser() if configured else default_state_file(cfg.robot.id)


def load_prior(cfg: Config, path: Path) -> Prior | None:
    """The saved calibration as the prior (sigmas inflated), or None (no file, or a bad one: logged)."""
    try:
        record = load_calibration(path)
        if record is None:
            log.info("localization: no calibration at %s yet; starting from the configured geometry", path)
            return None
        loc = cfg.localization
        prior = prior_from_record(record, cfg.robot.wheel_radius_m, cfg.robot.track_half_width_m,
                                  loc.prior_inflation, loc.prior_min_sigma_multiplier,
                                  (loc.apply_max_sigma_multiplier, loc.apply_max_sigma_track_fraction))
    except CalibrationFileError as exc:
        log.warning("localization: %s; starting from the configured geometry", exc)
        return None
    log.info("localization: prior from %s: C_r %.4f ± %.4f, C_l %.4f ± %.4f, l_a %.4f ± %.4f m", path,
             prior.right_radius_multiplier, prior.right_radius_multiplier_sigma, prior.left_radius_multiplier,
             prior.left_radius_multiplier_sigma, prior.track_half_width_m, prior.track_half_width_sigma_m)
    applied = [name for name, on in (("C_r, C_l", prior.apply_multipliers), ("l_a", prior.apply_track)) if on]
    log.info("localization: %s", f"{' and '.join(applied)} applied from the start (dead reckoning with them "
             "until the first fix)" if applied else "the saved sigmas are above the apply thresholds: "
             "the configured geometry until fixes bring them down")
    return prior


def run_prior(cfg: Config) -> Prior | None:
    """`run`: the prior from the state file (None: localization off, no file, or a bad one)."""
    return load_prior(cfg, state_file_path(cfg)) if cfg.localization.enabled else None


def warn_without_fix_input(cfg: Config, telemetry: bool) -> str | None:
    """`run`: a WARNING (returned, None if none) when localization is on but no fix can arrive.

    Real-time fixes come only over Zenoh (`<prefix>/fix`); without a session (telemetry.enabled:
    false or --no-telemetry) nothing subscribes, and the embedded simulator's sim.pose_fixes, which
    are published there too, go nowhere. Lock-step `simulate` hands its fixes over directly.
    """
    if telemetry or not cfg.localization.enabled:
        return None
    sim_fixes = cfg.sim is not None and cfg.sim.pose_fixes is not None
    message = ("localization.enabled: true but telemetry.enabled: false (or --no-telemetry): no Zenoh session, "
               "so nothing subscribes to <prefix>/fix and no pose fix can arrive"
               + (" (the embedded simulator's sim.pose_fixes are dropped too)" if sim_fixes else "")
               + "; the controller tracks the raw odometry with the configured geometry and the calibration "
                 "is not learnt (lock-step `simulate` is unaffected: it hands its fixes over directly)")
    log.warning("%s", message)
    return message


def start_saver(cfg: Config, core: ControlCore, stack: ExitStack) -> None:
    """`run`: save the calibration every save_period_s and once more when `stack` closes (after the loop)."""
    saver = saver_for(cfg, core)
    if saver is not None:
        saver.start()
        stack.callback(saver.stop)


def simulation_state(cfg: Config, state_file: str | None) -> tuple[Path | None, Prior | None]:
    """`simulate --state-file`: the file and the prior it holds; (None, None) without it or localization."""
    if not state_file or not cfg.localization.enabled:
        return None, None
    path = Path(state_file)
    return path, load_prior(cfg, path)


def finish_simulation(cfg: Config, core: ControlCore, state_path: Path | None) -> dict[str, Any]:
    """Summary entries of a simulation (none without localization); saves the calibration to state_path."""
    if core.params.localization is None:
        return {}
    if state_path is not None:
        saver = saver_for(cfg, core, state_path)
        if saver is not None:
            saver.save_now()
    return {"localization": localization_summary(core.localization_status())}


def saver_for(cfg: Config, core: ControlCore, path: Path | None = None) -> CalibrationSaver | None:
    """The state-file writer of a daemon with localization (None without); `run` starts it."""
    if core.params.localization is None:
        return None
    return CalibrationSaver(path or state_file_path(cfg), cfg.localization.save_period_s, cfg.robot.id,
                            cfg.robot.wheel_radius_m, core.localization_status, core.wall_clock)


def localization_params_from(cfg: Config, prior: Prior | None = None) -> LocalizationParams | None:
    """The core's localization parameters, or None when `localization.enabled` is false."""
    loc = cfg.localization
    if not loc.enabled:
        return None
    r = cfg.robot
    if prior is None:
        prior = Prior(
            right_radius_multiplier=r.right_radius_multiplier, left_radius_multiplier=r.left_radius_multiplier,
            track_half_width_m=r.track_half_width_m,
            right_radius_multiplier_sigma=loc.prior_sigma_multiplier,
            left_radius_multiplier_sigma=loc.prior_sigma_multiplier,
            track_half_width_sigma_m=loc.prior_sigma_track_fraction * r.track_half_width_m,
        )
    return LocalizationParams(
        wheel_radius_m=r.wheel_radius_m, track_half_width_m=r.track_half_width_m, prior=prior,
        lever_arm_m=(loc.lever_arm_m[0], loc.lever_arm_m[1]), yaw_offset_rad=loc.yaw_offset_rad,
        history_s=loc.history_s, latency_s=loc.latency_s, default_std_xy_m=loc.fix_std_xy_m,
        source_clock=loc.source_clock, min_latency_s=loc.min_latency_s, clock_window_s=loc.clock_window_s,
        default_std_theta_rad=loc.fix_std_theta_rad, wheel_noise_m=loc.wheel_noise_m,
        multiplier_walk_per_sqrt_m=loc.multiplier_walk_per_sqrt_m, track_walk_m_per_sqrt_m=loc.track_walk_m_per_sqrt_m,
        initial_sigma_theta_rad=loc.initial_sigma_theta_rad, gate_probability=loc.gate_probability,
        guard_probability=loc.guard_probability, guard_hold_s=loc.guard_hold_s,
        guard_off_after_init_s=loc.guard_off_after_init_s, turn_window_s=loc.turn_window_s,
        min_turn_rad=loc.min_turn_rad, freeze_below_travel_m=loc.freeze_below_travel_m,
        freeze_window_s=loc.freeze_window_s,
        multiplier_bounds=(loc.multiplier_bounds[0], loc.multiplier_bounds[1]),
        track_bounds_fraction=(loc.track_bounds_fraction[0], loc.track_bounds_fraction[1]),
        fused_timeout_s=loc.fused_timeout_s, lost_after_rejects=loc.lost_after_rejects,
        reacquire_fixes=loc.reacquire_fixes, initial_fixes=loc.initial_fixes,
        apply_max_sigma_multiplier=loc.apply_max_sigma_multiplier,
        apply_max_sigma_track_fraction=loc.apply_max_sigma_track_fraction, apply_period_s=loc.apply_period_s,
        apply_max_step_per_s=loc.apply_max_step_per_s, max_correction_m_per_s=loc.max_correction_m_per_s,
        max_correction_rad_per_s=loc.max_correction_rad_per_s, reanchor=loc.reanchor,
        reanchor_lateral_fraction=loc.reanchor_lateral_fraction, reanchor_lateral_max_s=loc.reanchor_lateral_max_s,
        probe_distance_m=loc.probe_distance_m, probe_speed_m_s=loc.probe_speed_m_s,
    )


def csv_extra(s: CycleSample) -> tuple[Any, ...]:
    """The LOCALIZATION_CSV_COLUMNS values of one cycle."""
    loc = s.localization
    if loc is None:
        return ("", "", "", "", s.odom_x_m, s.odom_y_m, s.odom_theta_rad)
    return (loc.right_radius_multiplier, loc.left_radius_multiplier, loc.track_half_width_m, loc.mode,
            s.odom_x_m, s.odom_y_m, s.odom_theta_rad)


def _round(value: float | None, digits: int = 6) -> float | None:
    return None if value is None or not math.isfinite(value) else round(value, digits)


def localization_summary(status: LocalizationStatus | None) -> dict[str, Any] | None:
    """The estimated parameters with their sigmas and the fix counts, for `simulate`'s summary."""
    if status is None:
        return None
    return {
        "mode": status.mode,
        "right_radius_multiplier": _round(status.right_radius_multiplier),
        "right_radius_multiplier_sigma": _round(status.right_radius_multiplier_sigma),
        "left_radius_multiplier": _round(status.left_radius_multiplier),
        "left_radius_multiplier_sigma": _round(status.left_radius_multiplier_sigma),
        "track_half_width_m": _round(status.track_half_width_m),
        "track_half_width_sigma_m": _round(status.track_half_width_sigma_m),
        "applied": [_round(status.applied_right_radius_multiplier), _round(status.applied_left_radius_multiplier),
                    _round(status.applied_track_half_width_m)],
        "nis_per_dof_recent": _round(status.nis_per_dof_recent, 3),
        "fixes": {"accepted": status.accepted, "rejected": status.rejected, "too_old": status.too_old,
                  "out_of_range": status.out_of_range},
        "clamped": status.clamped,
        "reacquired": status.reacquired,
        "probes": status.probes,
        "probe_failures": status.probe_failures,
        "clock_offset_s": _round(status.clock_offset_s),
        "clock_offset_fixes": status.clock_offset_fixes,
    }
