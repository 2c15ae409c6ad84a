"""The localization as plain data for `status.localization` and `cmd/calibration` (JSON-able).

Configured and estimated values side by side; sigmas as numbers (multipliers: plain fractions,
l_a in metres); `converged` says whether the estimate is below the threshold at which the
kinematics take it (localization.apply_max_sigma_*).
"""

from __future__ import annotations

import math
from typing import Any

from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.core.localization import LocalizationParams, LocalizationStatus

__all__ = ["calibration_reply", "status_dict"]


def _num(value: float | None) -> float | None:
    """JSON has no NaN: unknown values are null."""
    return None if value is None or not math.isfinite(value) else value


def status_dict(status: LocalizationStatus, configured: DiffDriveGeometry,
                params: LocalizationParams) -> dict[str, Any]:
    """`status.localization`: mode, pose source, geometry (configured / estimated / applied), NIS, fix counts."""
    return {
        "mode": status.mode,
        "source": status.source,
        "geometry": _geometry(status, configured, params),
        "nis_per_dof": _num(status.nis_per_dof),
        "nis_per_dof_recent": _num(status.nis_per_dof_recent),
        "fixes": {
            "accepted": status.accepted, "rejected": status.rejected, "too_old": status.too_old,
            "out_of_range": status.out_of_range, "before_start": status.before_start,
        },
        "last_fix_age_s": _num(status.last_fix_age_s),
        "clamped": status.clamped,
        "reacquired": status.reacquired,
        "acquiring": status.acquiring,  # start-up: fixes came, not yet enough that agree (no pose yet)
        "probing": status.probing,  # mode lost, the heading probe under way (added later: optional)
        "probes": status.probes,
        "probe_failures": status.probe_failures,
        "reanchors": status.reanchors,  # re-acquisitions after which the reference was re-anchored
        "reanchor_m": status.reanchor_m,  # the last one's shift of the reference along the path [m]
        "lost_reason": status.lost_reason,
        "guard_holds": status.guard_holds,
        "failed": status.failed,
        "distance_m": status.distance_m,
        "distance_since_fix_m": status.distance_since_fix_m,
        # localization.source_clock: unsynchronised: the estimated offset (loop clock minus the
        # source's [s]; null: synchronised, or no fix yet) and how many fixes it is the minimum over.
        "clock_offset_s": _num(status.clock_offset_s),
        "clock_offset_fixes": status.clock_offset_fixes,
    }


def _geometry(status: LocalizationStatus, configured: DiffDriveGeometry,
              params: LocalizationParams) -> dict[str, dict[str, Any]]:
    c_ok = max(status.right_radius_multiplier_sigma, status.left_radius_multiplier_sigma) \
        < params.apply_max_sigma_multiplier
    a_ok = status.track_half_width_sigma_m < params.apply_max_sigma_track_fraction * params.track_half_width_m
    rows = (
        ("right_radius_multiplier", configured.right_radius_multiplier, status.right_radius_multiplier,
         status.right_radius_multiplier_sigma, status.applied_right_radius_multiplier, c_ok),
        ("left_radius_multiplier", configured.left_radius_multiplier, status.left_radius_multiplier,
         status.left_radius_multiplier_sigma, status.applied_left_radius_multiplier, c_ok),
        ("track_half_width_m", configured.track_half_width_m, status.track_half_width_m,
         status.track_half_width_sigma_m, status.applied_track_half_width_m, a_ok),
    )
    return {
        name: {"configured": conf, "estimated": est, "sigma": sigma, "applied": applied, "converged": ok}
        for name, conf, est, sigma, applied, ok in rows
    }


def calibration_reply(status: LocalizationStatus | None, configured: DiffDriveGeometry,
                      params: LocalizationParams) -> dict[str, Any]:
    """`cmd/calibration`: what `wmr-drive send ROBOT calibration` prints as a YAML snippet."""
    if status is None:
        return {"mode": None, "geometry": None, "accepted_fixes": 0}
    return {
        "mode": status.mode,
        "geometry": _geometry(status, configured, params),
        "nis_per_dof": _num(status.nis_per_dof_recent),
        "accepted_fixes": status.accepted,
        "distance_since_fix_m": status.distance_since_fix_m,
    }
