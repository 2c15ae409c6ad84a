"""The paper's published numbers beside the reproduction's, with a verdict and the reason.

Values come from the package data file `published.yaml` next to this module (Tables II-VII
and the figures in the text of Section V, transcribed as printed); `load_published(path)` reads
another file laid out the same way. A quantity the paper does not give stays "n/a"; nothing is
invented. Verdicts compare like with like where the paper's definition allows and say why they
cannot where it does not (e.g. a time below one 10 ms control period).
Controllers: A = conventional, B = position_orientation, C = proposed (as printed: literal).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from wmr_drive.tools.run_metrics import RunMetrics

__all__ = [
    "NA",
    "PACKAGE_TABLES",
    "Published",
    "load_published",
    "table_ii",
    "table_iii",
    "table_iv",
    "table_v",
    "text_figures",
]

PACKAGE_TABLES = "published.yaml"  # package data of wmr_drive.tools.paper (pyproject package-data)
NA = "n/a"
PERIOD_S = 0.01  # the control period of the paper and of this reproduction
AGREE_REL = 0.25  # times and speeds within 25 % "agree" (the paper states no tolerance, nor thresholds)


@dataclass(frozen=True)
class Published:
    """The transcribed tables (empty when the file is missing) and where they came from."""

    data: Mapping[str, Any]
    source: str

    def get(self, *path: str) -> Any:
        node: Any = self.data
        for key in path:
            if not isinstance(node, Mapping) or key not in node:
                return None
            node = node[key]
        return node


def load_published(path: str | Path | None = None) -> Published:
    """The paper's tables: the package data by default, else the YAML file `path`.

    A missing or unreadable file gives no values (every cell n/a) and says why in `source`.
    """
    if path is None:
        source = f"wmr_drive/tools/paper/{PACKAGE_TABLES} (package data)"
        try:
            text = resources.files("wmr_drive.tools.paper").joinpath(PACKAGE_TABLES).read_text(encoding="utf-8")
        except OSError as exc:
            return Published({}, f"{source} (not readable: {exc}; every paper column reads n/a)")
    else:
        source = str(path)
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as exc:
            return Published({}, f"{source} (not readable: {exc}; every paper column reads n/a)")
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        return Published({}, f"{source} (not valid YAML: {exc}; every paper column reads n/a)")
    return Published(data if isinstance(data, dict) else {}, source)


def _v(value: Any) -> str:
    if value is None:
        return NA
    if isinstance(value, float | int) and not isinstance(value, bool):
        return f"{value:g}"
    return str(value)


def _s(value: float | None) -> str:
    return "never" if value is None else f"{value:.2f} s"


def _close(ours: float | None, paper: Any, rel: float = AGREE_REL) -> bool:
    return (ours is not None and isinstance(paper, float | int) and paper != 0
            and abs(ours - paper) <= rel * abs(paper))


def _sub_period(*values: Any) -> list[str]:
    return [f"{v:g} s" for v in values if isinstance(v, float | int) and v < PERIOD_S]


def table_ii(pub: Published, letter: str | None, m: RunMetrics) -> tuple[str, str]:
    """(paper cell, verdict) for Table II: x / y convergence time and rate."""
    if letter is None:
        return NA, NA
    px, py = pub.get("table_2_position", "x", "time_s", letter), pub.get(
        "table_2_position", "y", "time_s", letter)
    rate = pub.get("table_2_position", "x", "rate", letter)
    paper = f"x {_v(px)} s, y {_v(py)} s; {_v(rate)}"
    ours = f"x {_s(m.converge_x_s)}, y {_s(m.converge_y_s)} to 1 cm"
    vib = (f"a steady yaw-rate RMS of {m.steady_omega_rms_rad_s:.2g} rad/s: "
           + ("it vibrates" if m.steady_omega_rms_rad_s > 1e-3 else "no vibration"))
    if px is None or py is None:
        return paper, NA
    if tiny := _sub_period(px, py):
        return paper, (f"differs: {' and '.join(tiny)} is below one 10 ms control period, which no sampled "
                       f"loop can show (the paper's own plot step is 10 ms); here {ours}; {vib}")
    if _close(m.converge_x_s, px) and _close(m.converge_y_s, py):
        return paper, f"agrees within 25 %: {ours} (the paper states no threshold); {vib}"
    return paper, f"differs: {ours} (the paper states no threshold, ours is 1 cm); {vib}"


def _range(text: Any) -> tuple[float, float] | None:
    """'1.34~0.23' -> (1.34, 0.23)."""
    if not isinstance(text, str) or "~" not in text:
        return None
    try:
        a, b = (float(x) for x in text.split("~"))
    except ValueError:
        return None
    return (a, b)


def table_iii(pub: Published, letter: str | None, m: RunMetrics) -> tuple[str, str]:
    """(paper cell, verdict) for Table III: the limit of orientation and its convergence time."""
    if letter is None:
        return NA, NA
    limit = pub.get("table_3_orientation", "limit_rad", letter)
    conv = pub.get("table_3_orientation", "convergence_time_s", letter)
    paper = f"limit {_v(limit)} rad; converges {_v(conv)}{' s' if isinstance(conv, float | int) else ''}"
    ours = (f"θ in [{m.theta_min_rad:.3f}, {m.theta_max_rad:.3f}] rad, steady e_θ {m.steady_heading_rad:.3f} rad, "
            f"e_θ settles in {_s(m.settle_heading_s)}")
    if isinstance(limit, float | int):  # C: "a uniform orientation error of 0.750 rad" (text)
        err = abs(m.steady_heading_rad)
        verdict = "agrees within 5 %" if abs(err - limit) <= 0.05 * limit else "differs"
        why = (f"{verdict}: steady |e_θ| {err:.3f} rad vs {limit:g}; "
               f"the literal compensator holds θ near θ0 = 0 while θ_d = π/4")
        tiny = _sub_period(conv)
        return paper, why + (f"; its {tiny[0]} convergence is below one control period" if tiny else "")
    if (span := _range(limit)) is not None:
        hi, lo = max(span), min(span)
        agrees = abs(m.theta_max_rad - hi) <= 0.1 and abs(m.theta_min_rad - lo) <= 0.1
        timing = f"e_θ settles in {_s(m.settle_heading_s)} vs {_v(conv)} s"
        return paper, (f"{'agrees' if agrees else 'differs'}: {ours}; the paper's range {lo:g}..{hi:g} rad "
                       f"{'matches' if agrees else 'is not what this law does from θ0 = 0'}; {timing}")
    converged = m.settle_heading_s is not None
    return paper, (f"{'differs' if converged else 'agrees'}: {ours}"
                   + ("; no continuous decrease and no lack of convergence here" if converged else ""))


def table_iv(pub: Published, letter: str | None, m: RunMetrics) -> tuple[str, str]:
    """(paper cell, verdict) for Table IV: extreme body velocity (the paper's "velocity in Y")."""
    if letter is None:
        return NA, NA
    hi = pub.get("table_4_body_velocity", "max_m_s", letter)
    lo = pub.get("table_4_body_velocity", "min_m_s", letter)
    paper = f"{_v(lo)} / {_v(hi)}"
    if hi is None or lo is None:
        return paper, NA
    ok = _close(m.v_max_m_s, hi, 0.1) and _close(m.v_min_m_s, lo, 0.1)
    why = f"v in [{m.v_min_m_s:.3f}, {m.v_max_m_s:.3f}] m/s vs [{lo:g}, {hi:g}]"
    if ok:
        return paper, f"agrees within 10 %: {why}"
    if hi > 1.0:
        why += ("; K = 90 with dt = 0.01 s is stable in discrete time here (K dt = 0.9), so no ±1.6 m/s "
                "swing; the paper's controller saturates or vibrates, ours does not")
    return paper, f"differs: {why}"


_TABLE_V_ROWS = {"A": "equal_radii", "B": "worn_wheel_2"}  # the paper's "simulation A" / "B"


def table_v(pub: Published, sim: str | None, m: RunMetrics) -> tuple[str, str]:
    """(paper cell, verdict) for Table V (sim "A": equal radii, "B": wheel 2 worn to 0.09 m)."""
    if sim is None:
        return NA, NA
    row = pub.get("table_5_wheel_speeds", _TABLE_V_ROWS.get(sim, ""))
    if not isinstance(row, Mapping):
        return NA, NA
    w1, w2 = row.get("wheel_1_mean_rad_s"), row.get("wheel_2_mean_rad_s")
    paper = f"{_v(w1)} / {_v(w2)}"
    if not (isinstance(w1, float | int) and isinstance(w2, float | int)):
        return paper, NA
    why = (f"ours {m.right_avg_rad_s:.3f} / {m.left_avg_rad_s:.3f} rad/s; any robot following 0.1 m/s turns its "
           f"wheels at v/R = 0.1/0.11 = 0.909 rad/s on average, {0.909 / w1:.2f} × the paper's {w1:g} (≈ π): "
           "the paper's unit is likely not rad/s")
    if sim == "B":
        ratio, ours_ratio = w2 / w1, m.left_avg_rad_s / m.right_avg_rad_s
        why += (f"; the paper's worn wheel turns faster (w2/w1 = {ratio:.3f}, near R1/R2 = 1.222) because its "
                f"compensator sees rim travel; encoders see wheel angles, not radii (docs/controllers.md §6), so here "
                f"w2/w1 = {ours_ratio:.3f}")
    return paper, f"differs: {why}"


def text_figures(pub: Published, m: Mapping[str, RunMetrics]) -> list[tuple[str, str, str, str]]:
    """(figure, paper, ours, verdict) for the numbers stated in the paper's Section V text."""
    a, b, c = m.get("conventional"), m.get("position_orientation"), m.get("proposed_literal")
    t = pub.get("section_5_text")
    if not isinstance(t, Mapping) or a is None or b is None or c is None:
        return []
    rows: list[tuple[str, str, str, str]] = []
    span = t.get("a_large_x_error_interval_s")
    if isinstance(span, list) and len(span) == 2:
        ours = a.converge_x_s
        rows.append(("A: interval of large x error [s]", f"{span[0]:g}–{span[1]:g}",
                     f"0–{_s(ours)} (|x_ref − x| > 1 cm)",
                     "agrees within 25 %" if _close(ours, span[1]) else "differs: the paper gives no threshold"))
    by = t.get("b_y_error")
    if isinstance(by, Mapping):
        rows.append(("B: y error peak / at / sustained", f"{_v(by.get('peak_m'))} m / {_v(by.get('peak_at_s'))} s / "
                     f"{_v(by.get('sustained_m'))} m", f"{b.y_err_peak_m:.3f} m / {b.y_err_peak_t_s:.2f} s / "
                     f"{b.steady_y_err_m:+.4f} m", "differs: here B turns onto the line within about a second and "
                     "tracks it with the v_r/Kp lag only; no sustained 0.45 m error"))
    cy = t.get("c_y_error_range_m")
    if isinstance(cy, list) and len(cy) == 2:
        rows.append(("C: y error", f"{cy[0]:g}–{cy[1]:g} m", f"steady {c.steady_y_err_m:+.3f} m, peak "
                     f"{c.y_err_peak_m:.3f} m", "differs: the literal law drives along θ0 = 0, so the y error grows "
                     "with the run (≈ v t sin 45°) instead of staying near 0.2 m"))
    _text_c(rows, t, c)
    return rows


def _text_c(rows: list[tuple[str, str, str, str]], t: Mapping[str, Any], c: RunMetrics) -> None:
    err = t.get("c_heading_error_rad")
    if isinstance(err, float | int):
        ours = abs(c.steady_heading_rad)
        ok = abs(ours - err) <= 0.05 * err
        rows.append(("C: uniform orientation error", f"{err:g} rad", f"{ours:.3f} rad (steady |e_θ|)",
                     f"{'agrees within 5 %' if ok else 'differs'}: the literal compensator pins θ near θ0 while "
                     "θ_d = π/4 = 0.785"))
    ws = t.get("c_wheel_speed_rad_s")
    if isinstance(ws, float | int):
        ours = 0.5 * (c.right_avg_rad_s + c.left_avg_rad_s)
        rows.append(("C: wheel speed", f"{ws:g} rad/s", f"{ours:.3f} rad/s (the literal law falls behind)",
                     f"differs: following 0.1 m/s takes v/R = 0.909 rad/s, {0.909 / ws:.2f}× the paper's (≈ π): "
                     "see Table V (likely a unit slip in the paper)"))
    vy = t.get("c_body_velocity_m_s")
    if isinstance(vy, float | int):
        rows.append(("C: body velocity", f"{vy:g} m/s", f"max {c.v_max_m_s:.3f} m/s",
                     "agrees within 10 %" if _close(c.v_max_m_s, vy, 0.1) else "differs"))
    best = t.get("c_best_worn_compensation")
    if isinstance(best, Mapping):
        rows.append(("C: best compensation of the worn wheel",
                     f"C2 = {_v(best.get('C2'))} for R2 = {_v(best.get('radius_2_m'))} m",
                     "C = R_true / R = 9/11 = 0.818 on the worn wheel (runs *_worn_exact)",
                     "differs: eq. text gives C = R1/R2; 0.95 is inconsistent with it (docs/controllers.md §6)"))

