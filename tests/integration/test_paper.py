"""`wmr-drive paper --short` end to end, and `wmr-drive plot`.

The report's table values are checked against the CSV logs they came from, recomputed here
with csv + numpy and the definitions stated in the report (not by calling run_metrics).
"""

from __future__ import annotations

import csv
import importlib.util
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from wmr_drive.cli import main as cli
from wmr_drive.tools.paper.command import GROUPS
from wmr_drive.tools.paper.published import load_published

HAS_MATPLOTLIB = importlib.util.find_spec("matplotlib") is not None
needs_matplotlib = pytest.mark.skipif(not HAS_MATPLOTLIB, reason="matplotlib (the `plot` extra) is not installed")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("paper")
    rc = cli.main(["paper", "--out", str(out), "--short", "--readme-figure", str(out / "readme" / "diagonal.png")])
    assert rc == 0
    return out


def _index(report: Path) -> dict[str, Any]:
    data: dict[str, Any] = json.loads((report / "report.json").read_text(encoding="utf-8"))
    return data


def _read_csv(path: Path) -> dict[str, Any]:
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    out: dict[str, Any] = {k: np.array([float(r[k]) for r in rows]) for k in rows[0] if k != "state"}
    out["state"] = [r["state"] for r in rows]
    return out


def _window(log: dict[str, Any]) -> slice:
    """First TRACKING row to one past the last row where the reference position changed."""
    start = log["state"].index("TRACKING")
    end = len(log["state"])
    for i in range(len(log["state"]) - 1, start, -1):
        if log["x_ref_m"][i] != log["x_ref_m"][i - 1] or log["y_ref_m"][i] != log["y_ref_m"][i - 1]:
            end = i + 1
            break
    return slice(start, end)


def _table(report: Path, heading: str) -> dict[tuple[str, str], list[str]]:
    """Rows of the Markdown table under `heading`, keyed by (run label, condition)."""
    lines = (report / "report.md").read_text(encoding="utf-8").splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("## ") and heading in line)
    rows: dict[tuple[str, str], list[str]] = {}
    for line in lines[start + 1:]:
        if line.startswith("## "):
            break
        if line.startswith("| ") and not line.startswith("| run ") and not line.startswith("| ---"):
            cells = [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line.strip()[1:-1])]
            rows[(cells[0], cells[1])] = cells[2:]
    return rows


def _runs(report: Path) -> list[tuple[dict[str, Any], dict[str, Any], tuple[str, str]]]:
    """(index entry, CSV columns, table key) of every run."""
    return [(r, _read_csv(report / r["csv"]), (r["label"], GROUPS[r["group"]])) for r in _index(report)["runs"]]


def test_every_experiment_ran_to_the_end_and_left_its_csv(report: Path) -> None:
    runs = _index(report)["runs"]
    names = {r["name"] for r in runs}
    assert {"conventional", "position_orientation", "proposed_literal", "proposed_reference", "proposed",
            "proposed_profiled", "kanayama", "proposed_ff", "conventional_worn", "position_orientation_worn_c1",
            "proposed_worn_c1", "proposed_literal_worn_left"} <= names
    for r in runs:
        log = _read_csv(report / r["csv"])
        assert r["summary"]["fault"] is None, r["name"]
        assert log["t_s"][-1] == pytest.approx(15.0, abs=0.02)  # --short: 15 s of robot time


def test_table_v_average_wheel_speeds_match_the_csv_logs(report: Path) -> None:
    table = _table(report, "Table V")
    for _, log, key in _runs(report):
        w = _window(log)
        right, left = float(np.mean(log["right_rad_s"][w])), float(np.mean(log["left_rad_s"][w]))
        cells = table[key]
        assert float(cells[0]) == pytest.approx(right, abs=6e-5), key  # printed with 4 decimals
        assert float(cells[1]) == pytest.approx(left, abs=6e-5), key


def test_table_iii_orientation_limits_match_the_csv_logs(report: Path) -> None:
    table = _table(report, "Table III")
    for _, log, key in _runs(report):
        w = _window(log)
        cells = table[key]
        assert float(cells[0]) == pytest.approx(float(np.min(log["theta_rad"][w])), abs=6e-4), key
        assert float(cells[1]) == pytest.approx(float(np.max(log["theta_rad"][w])), abs=6e-4), key


def test_table_iv_body_velocity_limits_match_the_csv_logs(report: Path) -> None:
    table = _table(report, "Table IV")
    for entry, log, key in _runs(report):
        g = entry["believed_geometry"]
        w = _window(log)
        rim_right = g["right_radius_multiplier"] * g["wheel_radius_m"] * log["right_rad_s"][w]
        rim_left = g["left_radius_multiplier"] * g["wheel_radius_m"] * log["left_rad_s"][w]
        v = (rim_right + rim_left) / 2.0  # eq. 7
        omega = (rim_right - rim_left) / (2.0 * g["track_half_width_m"])
        cells = table[key]
        assert float(cells[0]) == pytest.approx(float(v.min()), abs=6e-5), key
        assert float(cells[1]) == pytest.approx(float(v.max()), abs=6e-5), key
        assert float(cells[2]) == pytest.approx(float(omega.min()), abs=6e-4), key
        assert float(cells[3]) == pytest.approx(float(omega.max()), abs=6e-4), key


def _converged_below(t: np.ndarray, error: np.ndarray, threshold: float) -> float | None:
    """Time after which |error| stays at or below threshold, by a plain backwards scan."""
    if abs(error[-1]) > threshold:
        return None
    k = len(error) - 1
    while k > 0 and abs(error[k - 1]) <= threshold:
        k -= 1
    return float(t[k] - t[0])


def test_table_ii_convergence_below_1_cm_matches_the_csv_logs(report: Path) -> None:
    table = _table(report, "Table II")
    for _, log, key in _runs(report):
        w = _window(log)
        expected = _converged_below(log["t_s"][w], log["distance_m"][w], 0.01)
        cell = table[key][2]
        if expected is None:
            assert cell == "never", key
        else:
            assert float(cell) == pytest.approx(expected, abs=0.006), key


def test_the_paper_columns_carry_the_published_values_and_only_on_the_paper_s_rows(report: Path) -> None:
    pub = load_published()  # the package data: in every clone and install
    assert pub.data, pub.source
    tables = {name: _table(report, name) for name in ("Table II", "Table III", "Table IV", "Table V")}
    letters = {r["name"]: r for r in _index(report)["runs"]}
    a = ("A conventional (K=90)", GROUPS["equal"])
    b = ("B position_orientation (Kp=20, Ko=14)", GROUPS["equal"])
    c = ("C proposed as printed (literal, Kn=0, no ff)", GROUPS["equal"])
    c_worn = (c[0], GROUPS["worn_left"])
    # Table II: x and y convergence times and rate, as printed; 0.001 s cannot be a sampled figure.
    assert tables["Table II"][a][-2] == "x 2.87 s, y 2.75 s; continuous vibration"
    assert tables["Table II"][b][-2] == "x 0.77 s, y 0.64 s; good"
    assert tables["Table II"][c][-2] == "x 0.001 s, y 0.012 s; very good"
    assert "below one 10 ms control period" in tables["Table II"][c][-1]
    assert tables["Table III"][b][-2] == "limit 1.34~0.23 rad; converges 0.877 s"
    assert tables["Table III"][c][-2] == "limit 0.75 rad; converges 0.002 s"
    assert tables["Table IV"][a][-2] == "-1.695 / 1.641"
    assert tables["Table IV"][c][-2] == "0.092 / 0.103"
    assert tables["Table V"][c][-2] == "0.288 / 0.285"
    assert tables["Table V"][c_worn][-2] == "0.286 / 0.36"
    for name, table in tables.items():
        for key, cells in table.items():
            verdict = cells[-1]
            assert verdict == "n/a" or verdict.startswith(("agrees", "differs")), (name, key, verdict)
            if key not in (a, b, c, c_worn):  # nothing invented for runs the paper did not make
                assert cells[-2:] == ["n/a", "n/a"], (name, key)
    assert len(letters) == len({k for t in tables.values() for k in t})
    text = _table(report, "Figures stated in the paper's text")
    assert any(k[0].startswith("C: uniform orientation error") for k in text)


def test_ground_truth_table_matches_the_last_rows_of_the_logs(report: Path) -> None:
    table = _table(report, "Ground truth")
    for _, log, key in _runs(report):
        odom_truth = math.hypot(log["x_m"][-1] - log["true_x_m"][-1], log["y_m"][-1] - log["true_y_m"][-1])
        truth_ref = math.hypot(log["x_ref_m"][-1] - log["true_x_m"][-1], log["y_ref_m"][-1] - log["true_y_m"][-1])
        cells = table[key]
        assert float(cells[0]) == pytest.approx(odom_truth * 1e3, abs=6e-3), key  # mm, 2 decimals
        assert float(cells[2]) == pytest.approx(truth_ref * 1e3, abs=6e-3), key


def test_steady_lags_of_the_fast_controllers_match_v_r_over_the_gain(report: Path) -> None:
    table = _table(report, "Steady-state errors")
    for name, gain in (("conventional", 90.0), ("position_orientation", 20.0)):
        _, log, key = next(x for x in _runs(report) if x[0]["name"] == name)
        w = _window(log)
        along = log["along_track_m"][w]
        tail = along[len(along) - round(0.2 * len(along)):]
        expected_mm = 0.1 / gain * 1e3  # v = K e_t = v_r: 1.11 mm and 5.00 mm
        assert float(np.mean(tail)) * 1e3 == pytest.approx(expected_mm, rel=0.03), name
        assert float(table[key][0]) == pytest.approx(float(np.mean(tail)) * 1e3, abs=6e-3), name


def test_a_worn_wheel_is_invisible_to_odometry_and_c1_fixes_it(report: Path) -> None:
    runs = {r["name"]: r for r in _index(report)["runs"]}
    worn = _read_csv(report / runs["conventional_worn"]["csv"])
    fixed = _read_csv(report / runs["conventional_worn_c1"]["csv"])

    def odom_truth(log: dict[str, Any]) -> float:
        return math.hypot(log["x_m"][-1] - log["true_x_m"][-1], log["y_m"][-1] - log["true_y_m"][-1])

    # 1 m line: with C1 = 1 the true path curls (centimetres); with C1 = 0.818 it is sub-millimetre.
    assert odom_truth(worn) > 0.05
    assert odom_truth(fixed) < 0.002


def test_the_report_states_the_measured_runtime(report: Path) -> None:
    text = (report / "report.md").read_text(encoding="utf-8")
    total = _index(report)["total_wall_s"]
    assert f"whole command {total:.1f} s wall" in text
    assert total < 600  # generous sanity bound only; the machine is shared


@needs_matplotlib
def test_every_figure_is_a_non_empty_png(report: Path) -> None:
    for name in ("fig8.png", "fig9.png", "diagonal.png", "readme/diagonal.png"):
        data = (report / name).read_bytes()
        assert len(data) > 10_000, name
        assert data[:8] == PNG_MAGIC, name


@needs_matplotlib
def test_plot_draws_a_simulate_csv(report: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run.png"
    rc = cli.main(["plot", str(report / "runs" / "kanayama.csv"), "--out", str(out), "--truth"])
    assert rc == 0
    assert out.read_bytes()[:8] == PNG_MAGIC
    rc = cli.main(["plot", str(report / "runs" / "proposed.csv"), "--out", str(out), "--log-time"])  # paper layout
    assert rc == 0
    assert out.read_bytes()[:8] == PNG_MAGIC
    assert str(out) in capsys.readouterr().out


@needs_matplotlib
def test_plot_draws_a_record_csv_without_truth_and_with_gaps(report: Path, tmp_path: Path) -> None:
    src = report / "runs" / "position_orientation.csv"
    with open(src, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    columns = [c for c in rows[0] if not c.startswith("true_")]  # the record CSV's columns
    rec = tmp_path / "record.csv"
    with open(rec, "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, columns, extrasaction="ignore")
        writer.writeheader()
        for i, row in enumerate(rows):
            if i % 7 == 3:
                row["right_rad_s"] = ""  # a lost wheels sample
            writer.writerow(row)
    rc = cli.main(["plot", str(rec)])  # default output: record.png beside it
    assert rc == 0
    assert (tmp_path / "record.png").read_bytes()[:8] == PNG_MAGIC


def test_plot_refuses_a_csv_that_is_not_a_run_log(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n", encoding="utf-8")
    assert cli.main(["plot", str(bad), "--out", str(tmp_path / "bad.png")]) == 2
    assert not (tmp_path / "bad.png").exists()


@needs_matplotlib
def test_plot_time_axes_are_linear_unless_log_time_is_asked(report: Path, tmp_path: Path) -> None:
    import matplotlib.pyplot as plt

    from wmr_drive.tools import plot
    from wmr_drive.tools.run_metrics import load_run_csv

    series = [plot.Series("proposed", load_run_csv(report / "runs" / "proposed.csv"))]
    scales = {}
    for log_time in (False, True):
        plot.layout_figure(series, tmp_path / f"f{log_time}.png", title="t", log_time=log_time)
        fig = plt.figure()  # the figure above is closed; redraw its axes' scales through the helper
        axes = [fig.add_subplot(4, 4, i + 1) for i in range(13)]
        plot._style_axes(axes, "odometry", log_time)
        scales[log_time] = {ax.get_xscale() for ax in axes[4:]}
        plt.close(fig)
    assert scales[False] == {"linear"}
    assert scales[True] == {"symlog"}
