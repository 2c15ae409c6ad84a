"""A synthetic wheel for the identify tests: a continuous first-order lag after a dead time, sampled."""

from __future__ import annotations

import math

import numpy as np

T_S = 0.01
SUBSTEPS = 20  # the synthetic wheel is integrated at T / 20 so a fractional dead time is exact


def steps(levels: list[float], hold_s: float = 1.0) -> np.ndarray:
    """A staircase of commands, each held hold_s [s], one value per period."""
    per = round(hold_s / T_S)
    return np.repeat(np.asarray(levels, dtype=np.float64), per)


def ramp_limited(u: np.ndarray, accel_rad_s2: float) -> np.ndarray:
    """What the daemon's limiter sends: each period at most accel·T away from the last."""
    out = np.empty_like(u)
    last = 0.0
    for i, target in enumerate(u):
        last += max(-accel_rad_s2 * T_S, min(accel_rad_s2 * T_S, target - last))
        out[i] = last
    return out


def wheel(u: np.ndarray, *, tau_s: float, delay_s: float, gain: float = 1.0, noise_rad_s: float = 0.0,
           seed: int = 0) -> np.ndarray:
    """Measured speed y[k] at t = k·T of a continuous lag (tau, gain) after a dead time, u held per period."""
    h = T_S / SUBSTEPS
    n = len(u)
    y = np.zeros(n)
    w = 0.0
    decay = math.exp(-h / tau_s)
    for k in range(1, n):
        for s in range(SUBSTEPS):
            t_mid = (k - 1) * T_S + (s + 0.5) * h - delay_s  # the command that reaches the wheel now
            j = math.floor(t_mid / T_S + 1e-12)
            cmd = u[j] if j >= 0 else 0.0
            w = gain * cmd + (w - gain * cmd) * decay
        y[k] = w
    if noise_rad_s:
        y = y + np.random.default_rng(seed).normal(0.0, noise_rad_s, n)
    return y


def t_axis(n: int) -> np.ndarray:
    return np.arange(n) * T_S
