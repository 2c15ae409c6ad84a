"""What the localization estimator costs per control cycle: for `wmr-drive bench --calibration`.

`estimator_cost()` times the pure estimator on this machine (no daemon, no simulator): one
prediction per tick, and a fix captured `fix_age_s` ago (applied at its capture time, then the
later ticks replayed) while the robot drives a gentle arc at 0.1 m/s with fixes at 5 Hz. The
issue's budget: predict <= 50 µs per cycle and a 200 ms-old fix <= 1 ms, so the 100 Hz loop is
unaffected.
"""

from __future__ import annotations

import math
import statistics
import time
from typing import Any

from wmr_drive.core.localization import Estimator, LocalizationParams, PoseFix, Prior

__all__ = ["estimator_cost"]

_R_M = 0.11
_LA_M = 0.32


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def estimator_cost(repeats: int = 300, rate_hz: float = 100.0, fix_age_s: float = 0.2) -> dict[str, Any]:
    """Median and p99 of one prediction [µs] and of one fix fix_age_s old [ms], over `repeats` each."""
    if repeats < 1 or not rate_hz > 0.0 or not 0.0 <= fix_age_s < 1.0:
        raise ValueError("estimator_cost: repeats >= 1, rate_hz > 0, 0 <= fix_age_s < history (1 s)")
    params = LocalizationParams(_R_M, _LA_M, Prior(1.0, 1.0, _LA_M))
    est = Estimator(params, (0.0, 0.0, 0.0))
    dt = 1.0 / rate_hz
    wheel_r = 0.1 * dt / _R_M * 1.001  # slightly unequal wheels: an arc, every Jacobian term non-zero
    wheel_l = 0.1 * dt / _R_M
    truth: list[tuple[float, float, float, float]] = []  # (t, x, y, theta) of the model's own motion
    x = y = th = 0.0
    t = 0.0
    est.predict(t, 0.0, 0.0)
    predict_s: list[float] = []
    fix_s: list[float] = []
    period_fix = round(rate_hz / 5.0)
    k = 0
    while len(predict_s) < repeats or len(fix_s) < repeats:
        k += 1
        t = k * dt
        u_r, u_l = _R_M * wheel_r, _R_M * wheel_l
        s, a = 0.5 * (u_r + u_l), (u_r - u_l) / (2.0 * _LA_M)
        x, y, th = x + s * math.cos(th + 0.5 * a), y + s * math.sin(th + 0.5 * a), th + a
        truth.append((t, x, y, th))
        del truth[:-int(2.0 * rate_hz)]
        t0 = time.perf_counter()
        est.predict(t, u_r, u_l)
        predict_s.append(time.perf_counter() - t0)
        if k % period_fix == 0 and t > fix_age_s + 0.1:
            tc, fx, fy, _ = truth[-1 - round(fix_age_s * rate_hz)]
            fix = PoseFix(fx, fy, None, tc, 0.01, None, "bench")
            t0 = time.perf_counter()
            est.apply_fix(fix)
            elapsed = time.perf_counter() - t0
            if k > 3 * rate_hz:  # the first fix initialises (cheaper): time steady-state fixes only
                fix_s.append(elapsed)
    return {
        "predict_us_median": 1e6 * statistics.median(predict_s),
        "predict_us_p99": 1e6 * _percentile(predict_s, 0.99),
        "fix_ms_median": 1e3 * statistics.median(fix_s),
        "fix_ms_p99": 1e3 * _percentile(fix_s, 0.99),
        "fix_age_s": fix_age_s,
        "replayed_ticks": round(fix_age_s * rate_hz),
        "fixes_accepted": est.counters["accepted"],
        "fixes_rejected": est.counters["rejected"],
    }
