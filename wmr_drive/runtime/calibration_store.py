"""The calibration state file: the estimated C_r, C_l, l_a with their sigmas, saved and loaded.

# spec: calibration.md §1.9 (persistence). Written on stop and every save_period_s by
# `CalibrationSaver` (its own thread: the control thread never writes a file), loaded at start
# by the composition root as the filter's prior with the sigmas inflated. The robot config is
# never rewritten: `wmr-drive send ROBOT calibration` prints a snippet to paste into it.

Default location: `$STATE_DIRECTORY/<robot>/calibration.json` under systemd (the unit's
`StateDirectory=wmr-drive`: /var/lib/wmr-drive), else `$XDG_STATE_HOME/wmr-drive/<robot>/` or
`~/.local/state/wmr-drive/<robot>/`. Written atomically (a temporary file renamed over it).
"""

from __future__ import annotations

import logging
import math
import os
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path

import msgspec

from wmr_drive.core.localization import LocalizationStatus, Prior

__all__ = [
    "CalibrationFileError",
    "CalibrationRecord",
    "CalibrationSaver",
    "default_state_file",
    "load_calibration",
    "prior_from_record",
    "record_from_status",
    "save_calibration",
]

log = logging.getLogger(__name__)
FORMAT_VERSION = 1


class CalibrationFileError(Exception):
    """The state file exists but cannot be read or is not a calibration record."""


class CalibrationRecord(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """What the state file holds (JSON). Multipliers are relative to wheel_radius_m."""

    version: int = FORMAT_VERSION
    robot_id: str
    wheel_radius_m: float  # the nominal R the multipliers refer to
    right_radius_multiplier: float
    right_radius_multiplier_sigma: float
    left_radius_multiplier: float
    left_radius_multiplier_sigma: float
    track_half_width_m: float
    track_half_width_sigma_m: float
    distance_m: float  # wheel travel of the run that wrote it
    distance_since_fix_m: float  # wheel travel since its newest accepted fix
    accepted_fixes: int
    saved_unix_s: float
    last_fix_unix_s: float | None


def default_state_file(robot_id: str, environ: Mapping[str, str] | None = None) -> Path:
    """Where the calibration of robot_id lives when `localization.state_file` is not set."""
    env = os.environ if environ is None else environ
    state_dir = env.get("STATE_DIRECTORY", "").split(":")[0]
    if state_dir:
        return Path(state_dir) / robot_id / "calibration.json"
    xdg = env.get("XDG_STATE_HOME", "")
    base = Path(xdg) if xdg else Path(env.get("HOME", str(Path.home()))) / ".local" / "state"
    return base / "wmr-drive" / robot_id / "calibration.json"


def load_calibration(path: Path) -> CalibrationRecord | None:
    """The record in `path`, or None if there is no such file; CalibrationFileError if it is bad."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise CalibrationFileError(f"{path}: cannot read: {exc.strerror}") from None
    try:
        record = msgspec.json.decode(data, type=CalibrationRecord)
    except msgspec.DecodeError as exc:
        raise CalibrationFileError(f"{path}: not a calibration record: {exc}") from None
    values = (record.right_radius_multiplier, record.left_radius_multiplier, record.track_half_width_m,
              record.right_radius_multiplier_sigma, record.left_radius_multiplier_sigma,
              record.track_half_width_sigma_m, record.wheel_radius_m)
    if record.version != FORMAT_VERSION or not all(math.isfinite(v) and v > 0.0 for v in values):
        raise CalibrationFileError(f"{path}: version {record.version} or non-positive values: ignored")
    return record


def save_calibration(path: Path, record: CalibrationRecord) -> None:
    """Write `record` atomically (creating the folder); OSError on failure."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(msgspec.json.format(msgspec.json.encode(record), indent=2) + b"\n")
    os.replace(tmp, path)


def record_from_status(status: LocalizationStatus, robot_id: str, wheel_radius_m: float,
                       wall_now_s: float) -> CalibrationRecord:
    age = status.last_fix_age_s
    return CalibrationRecord(
        robot_id=robot_id, wheel_radius_m=wheel_radius_m,
        right_radius_multiplier=status.right_radius_multiplier,
        right_radius_multiplier_sigma=status.right_radius_multiplier_sigma,
        left_radius_multiplier=status.left_radius_multiplier,
        left_radius_multiplier_sigma=status.left_radius_multiplier_sigma,
        track_half_width_m=status.track_half_width_m, track_half_width_sigma_m=status.track_half_width_sigma_m,
        distance_m=status.distance_m, distance_since_fix_m=status.distance_since_fix_m,
        accepted_fixes=status.accepted, saved_unix_s=wall_now_s,
        last_fix_unix_s=None if age is None else wall_now_s - age,
    )


def prior_from_record(record: CalibrationRecord, wheel_radius_m: float, track_half_width_m: float,
                      inflation: float, min_sigma_fraction: float,
                      apply_max_sigma: tuple[float, float] = (0.0, 0.0)) -> Prior:
    """The filter's prior from a saved calibration: sigmas x inflation, at least min_sigma_fraction
    (l_a: that fraction of the configured l_a). Raises CalibrationFileError if it was saved for
    another nominal wheel radius (its multipliers would mean something else).

    apply_max_sigma: the apply thresholds (multipliers [-], l_a as a fraction of the configured
    l_a); a group whose *saved* sigmas are below them is applied from the start (Prior.apply_*).
    """
    if not math.isclose(record.wheel_radius_m, wheel_radius_m, rel_tol=1e-9):
        raise CalibrationFileError(
            f"saved for robot.wheel_radius_m {record.wheel_radius_m} m, configured {wheel_radius_m} m: ignored")
    min_c = min_sigma_fraction
    min_a = min_sigma_fraction * track_half_width_m
    return Prior(
        right_radius_multiplier=record.right_radius_multiplier,
        left_radius_multiplier=record.left_radius_multiplier,
        track_half_width_m=record.track_half_width_m,
        right_radius_multiplier_sigma=max(record.right_radius_multiplier_sigma * inflation, min_c),
        left_radius_multiplier_sigma=max(record.left_radius_multiplier_sigma * inflation, min_c),
        track_half_width_sigma_m=max(record.track_half_width_sigma_m * inflation, min_a),
        apply_multipliers=max(record.right_radius_multiplier_sigma, record.left_radius_multiplier_sigma)
        < apply_max_sigma[0],
        apply_track=record.track_half_width_sigma_m < apply_max_sigma[1] * track_half_width_m,
    )


class CalibrationSaver:
    """Saves the latest calibration every period_s and once more on stop(), on its own thread.

    `latest` returns the newest LocalizationStatus (or None); nothing is written before the filter
    accepted a fix (a run without fixes leaves an existing file alone). Failures are logged,
    never raised: persistence must not stop the daemon.
    """

    def __init__(self, path: Path, period_s: float, robot_id: str, wheel_radius_m: float,
                 latest: Callable[[], LocalizationStatus | None],
                 wall_clock: Callable[[], float] = time.time) -> None:
        self.path = path
        self._period_s = period_s
        self._robot_id = robot_id
        self._wheel_radius_m = wheel_radius_m
        self._latest = latest
        self._wall_clock = wall_clock
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="wmr-calibration", daemon=True)
        self.saves = 0
        self.last_error: str | None = None

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread, then save once more (call after the control loop stopped)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self.save_now()

    def save_now(self) -> bool:
        status = self._latest()
        if status is None or status.accepted == 0:
            return False
        try:
            record = record_from_status(status, self._robot_id, self._wheel_radius_m, self._wall_clock())
            save_calibration(self.path, record)
        except Exception as exc:  # a full disk or a read-only folder must not stop the daemon
            text = f"{self.path}: cannot save the calibration: {exc}"
            if text != self.last_error:
                log.warning("%s", text)
            self.last_error = text
            return False
        self.saves += 1
        self.last_error = None
        return True

    def _run(self) -> None:
        while not self._stop.wait(self._period_s):
            self.save_now()
