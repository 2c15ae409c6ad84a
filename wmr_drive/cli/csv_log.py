"""The `simulate --log run.csv` file: one row per cycle, written in batches.

Rows are kept as tuples and handed to the csv writer `BATCH_ROWS` at a time (one call instead of
one per cycle); the bytes are the same as row by row: the csv module formats each value alike.
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from typing import Any, TextIO

from wmr_drive.core.samples import CycleSample

__all__ = ["BATCH_ROWS", "CSV_COLUMNS", "CsvLog"]

CSV_COLUMNS = (
    "t_s", "x_m", "y_m", "theta_rad", "x_ref_m", "y_ref_m", "theta_ref_rad",
    "along_track_m", "cross_track_m", "distance_m", "heading_err_rad",
    "right_cmd_rad_s", "left_cmd_rad_s", "right_rad_s", "left_rad_s",
    "true_x_m", "true_y_m", "true_theta_rad", "state", "v_ref_m_s", "omega_ref_rad_s",
)
BATCH_ROWS = 2048  # rows held before they go to the file (about 0.4 MB of text)

_Row = tuple[Any, ...]
ExtraColumns = tuple[tuple[str, ...], Callable[[CycleSample], tuple[Any, ...]]]
"""More columns after CSV_COLUMNS: their names, and their values from one cycle's sample."""


class CsvLog:
    """The header at once, then rows in batches; `flush()` writes what is held (call it at the end)."""

    def __init__(self, fh: TextIO, extra: ExtraColumns | None = None) -> None:
        self._writer = csv.writer(fh)
        self._writer.writerow(CSV_COLUMNS + (extra[0] if extra is not None else ()))
        self._extra = extra[1] if extra is not None else None
        self._rows: list[_Row] = []

    def add(self, t_s: float, s: CycleSample, truth: tuple[float, float, float]) -> None:
        """One cycle's row: loop time [s] (4 decimals), the sample, the true pose [m, m, rad]."""
        row: _Row = (
            f"{t_s:.4f}", s.x_m, s.y_m, s.theta_rad, s.x_ref_m, s.y_ref_m, s.theta_ref_rad,
            s.along_track_m, s.cross_track_m, s.distance_m, s.heading_rad,
            s.right_cmd_rad_s, s.left_cmd_rad_s, s.right_rad_s, s.left_rad_s,
            truth[0], truth[1], truth[2], s.state, s.v_ref_m_s, s.omega_ref_rad_s,
        )
        self._rows.append(row if self._extra is None else row + self._extra(s))
        if len(self._rows) >= BATCH_ROWS:
            self.flush()

    def flush(self) -> None:
        """Write the rows held so far."""
        if self._rows:
            self._writer.writerows(self._rows)
            self._rows.clear()
