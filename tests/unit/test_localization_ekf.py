"""The EKF arithmetic (core/localization/ekf.py) against numerical derivatives and a numpy reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wmr_drive.core.localization.ekf import ProcessNoise, chi2_quantile, innovation, predict, update

X0 = [0.3, -0.2, 0.7, 0.9, 1.05, 0.33]
NO_NOISE = ProcessNoise(0.0, 0.0, 0.0, 0.0)
U_R, U_L = 0.004, 0.0025  # an arc: every Jacobian entry is non-zero


def _spd(seed: int, scale: float = 1e-3) -> np.ndarray:
    a = np.random.default_rng(seed).normal(size=(6, 6))
    return a @ a.T * scale


def _numeric_jacobian(fn, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    cols = []
    for j in range(len(x)):
        e = np.zeros(len(x))
        e[j] = h
        cols.append((fn(x + e) - fn(x - e)) / (2 * h))
    return np.array(cols).T


def test_predict_propagates_the_covariance_with_the_jacobian_of_the_motion() -> None:
    p = _spd(1)

    def f(x: np.ndarray) -> np.ndarray:
        return np.array(predict(list(x), p.tolist(), U_R, U_L, NO_NOISE)[0])

    jac = _numeric_jacobian(f, np.array(X0))
    _, p_new = predict(X0, p.tolist(), U_R, U_L, NO_NOISE)
    assert np.allclose(np.array(p_new), jac @ p @ jac.T, rtol=1e-7, atol=1e-12)


def test_predict_adds_wheel_noise_through_its_jacobian_and_the_walk_by_distance() -> None:
    noise = ProcessNoise(wheel_noise_m=2.5e-3, wheel_floor_m=1e-4, multiplier_walk_per_sqrt_m=3e-2,
                         track_walk_m_per_sqrt_m=2e-2)
    zero = np.zeros((6, 6))

    def f(n: np.ndarray) -> np.ndarray:
        # A true rim travel C u + n is a nominal travel u + n / C.
        return np.array(predict(X0, zero.tolist(), U_R + n[0] / X0[3], U_L + n[1] / X0[4], NO_NOISE)[0])

    g = _numeric_jacobian(f, np.zeros(2))
    d_r, d_l = X0[3] * U_R, X0[4] * U_L
    q_w = np.diag([2.5e-3 * d_r + 1e-8, 2.5e-3 * d_l + 1e-8])
    dist = 0.5 * (d_r + d_l)
    q_p = np.diag([0, 0, 0, 9e-4 * dist, 9e-4 * dist, 4e-4 * dist])
    _, p_new = predict(X0, zero.tolist(), U_R, U_L, noise)
    assert np.allclose(np.array(p_new), g @ q_w @ g.T + q_p, rtol=1e-6, atol=1e-14)


def test_standing_still_adds_no_parameter_walk() -> None:
    noise = ProcessNoise(2.5e-5, 1e-5, 3e-4, 3e-4)
    p = _spd(2)
    x_new, p_new = predict(X0, p.tolist(), 0.0, 0.0, noise)
    assert x_new == X0
    assert np.array_equal(np.array(p_new)[3:, 3:], p[3:, 3:])


@pytest.mark.parametrize("heading", [False, True])
@pytest.mark.parametrize(("multipliers", "track"), [(True, True), (False, True), (True, False), (False, False)])
def test_update_is_the_joseph_form_also_with_frozen_parameters(heading: bool, multipliers: bool, track: bool) -> None:
    p = _spd(3)
    lever, yaw = (0.12, -0.05), 0.02
    z = (0.31, -0.19, 0.75 if heading else None)
    var_xy, var_th = 1e-4, 1e-3
    inn = innovation(X0, p.tolist(), z, var_xy, var_th if heading else None, lever, yaw)
    th = X0[2]
    m = 3 if heading else 2
    h = np.zeros((m, 6))
    h[0, 0] = h[1, 1] = 1.0
    h[0, 2] = -lever[0] * math.sin(th) - lever[1] * math.cos(th)
    h[1, 2] = lever[0] * math.cos(th) - lever[1] * math.sin(th)
    pred = [X0[0] + lever[0] * math.cos(th) - lever[1] * math.sin(th),
            X0[1] + lever[0] * math.sin(th) + lever[1] * math.cos(th)]
    r = np.diag([var_xy, var_xy] + ([var_th] if heading else []))
    if heading:
        h[2, 2] = 1.0
        pred.append(th + yaw)
    nu = np.array([v for v in z if v is not None]) - np.array(pred)
    s = h @ p @ h.T + r
    k = p @ h.T @ np.linalg.inv(s)
    if not multipliers:
        k[3:5] = 0.0
    if not track:
        k[5] = 0.0
    a = np.eye(6) - k @ h
    x_new, p_new = update(X0, p.tolist(), inn, update_multipliers=multipliers, update_track=track)
    assert inn.d2 == pytest.approx(float(nu @ np.linalg.solve(s, nu)), rel=1e-12)
    assert np.allclose(x_new, np.array(X0) + k @ nu, rtol=0, atol=1e-14)
    assert np.allclose(np.array(p_new), a @ p @ a.T + k @ r @ k.T, rtol=1e-9, atol=1e-15)
    assert np.array_equal(np.array(p_new), np.array(p_new).T)
    if not multipliers:
        assert x_new[3:5] == X0[3:5]
    if not track:
        assert x_new[5] == X0[5]


def test_heading_innovation_is_wrapped() -> None:
    p = _spd(4)
    inn = innovation([0, 0, math.pi - 0.01, 1, 1, 0.32], p.tolist(), (0.0, 0.0, -math.pi + 0.01), 1e-4, 1e-3,
                     (0.0, 0.0), 0.0)
    assert inn.nu[2] == pytest.approx(0.02)


@pytest.mark.parametrize(("probability", "dof", "expected"), [
    (0.999, 2, 13.816), (0.99, 2, 9.210), (0.999, 3, 16.266), (0.99, 3, 11.345), (0.95, 3, 7.815), (0.95, 1, 3.841),
])
def test_chi_square_quantiles_match_the_tables(probability: float, dof: int, expected: float) -> None:
    assert chi2_quantile(probability, dof) == pytest.approx(expected, abs=1e-3)
