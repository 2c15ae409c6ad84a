"""The augmented-state EKF's arithmetic: prediction by the encoder increments, pose-fix update. Pure.

# Design and its departures from the textbook filter: docs/localization.md; the equations are written out below.
State X = [x, y, theta, C_r, C_l, l_a] (m, m, rad, -, -, m), covariance P (6x6, a list of six
row lists, symmetric). Wheel 1 = right, theta CCW-positive, as in core.kinematics.

Prediction over a tick with nominal rim travels u_r = R dphi_r, u_l = R dphi_l [m] (midpoint
integration: no half-tick lag, no a -> 0 branch; it differs from the exact arc by O(s a^2/24)):
    s = (C_r u_r + C_l u_l)/2,  a = (C_r u_r - C_l u_l)/(2 l_a),  phi = theta + a/2
    x += s cos(phi),  y += s sin(phi),  theta += a,  parameters: random walk
    P' = F P F^T + G Q_w G^T + Q_p
Q_w = diag(k_w |C_r u_r| + s0^2, k_w |C_l u_l| + s0^2) (wheel noise ~ distance rolled, Chong &
Kleeman 1997); Q_p = diag(q_C^2 d, q_C^2 d, q_a^2 d), d = (|C_r u_r| + |C_l u_l|)/2, so nothing
drifts while parked.

Update by a fix of the point at lever arm (d_x, d_y) in the robot frame, optionally with the
heading (plus a fixed yaw offset): h(X) = [x + d_x cos th - d_y sin th, y + d_x sin th +
d_y cos th, th + dth0]. H is zero in the parameter columns: the parameters move through the
cross-covariance the prediction builds. Joseph form, valid for a gain whose parameter rows were
zeroed (a Schmidt or "consider" update freezes them):
    P' = (I - K H) P (I - K H)^T + K R K^T = P - K M - (K M)^T + K S K^T,  M = H P.

Written in plain Python on 6-element lists, exploiting the structure of F and H (a 6x6 numpy
product costs more in call overhead than these few hundred multiplications).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from wmr_drive.core.angles import wrap_to_pi

__all__ = [
    "CL",
    "CR",
    "LA",
    "TH",
    "Innovation",
    "Matrix",
    "ProcessNoise",
    "chi2_quantile",
    "innovation",
    "predict",
    "update",
]

X_, Y_, TH, CR, CL, LA = range(6)
Matrix = list[list[float]]


@dataclass(frozen=True, slots=True)
class ProcessNoise:
    """wheel_noise_m: k_w, wheel travel variance per metre rolled [m^2/m]; wheel_floor_m: s0 [m];
    multiplier_walk_per_sqrt_m: q_C [1/sqrt(m)]; track_walk_m_per_sqrt_m: q_a [m/sqrt(m)]."""

    wheel_noise_m: float
    wheel_floor_m: float
    multiplier_walk_per_sqrt_m: float
    track_walk_m_per_sqrt_m: float


def predict(x: list[float], p: Matrix, u_r_m: float, u_l_m: float, noise: ProcessNoise) -> tuple[list[float], Matrix]:
    """The state and covariance after a tick of nominal rim travels u_r_m, u_l_m [m] (new lists)."""
    th, cr, cl, la = x[2], x[3], x[4], x[5]
    d_r = cr * u_r_m
    d_l = cl * u_l_m
    s = 0.5 * (d_r + d_l)
    inv_2la = 0.5 / la
    a = (d_r - d_l) * inv_2la
    phi = th + 0.5 * a
    c = math.cos(phi)
    sn = math.sin(phi)
    x_new = [x[0] + s * c, x[1] + s * sn, th + a, cr, cl, la]
    # Jacobian rows of x, y, theta: d/dtheta, then d/d(C_r, C_l, l_a) through s and a.
    hs = 0.5 * s
    da_r, da_l, da_a = u_r_m * inv_2la, -u_l_m * inv_2la, -a / la
    ds_r, ds_l = 0.5 * u_r_m, 0.5 * u_l_m
    f_x = (-s * sn, ds_r * c - hs * sn * da_r, ds_l * c - hs * sn * da_l, -hs * sn * da_a)
    f_y = (s * c, ds_r * sn + hs * c * da_r, ds_l * sn + hs * c * da_l, hs * c * da_a)
    f_th = (da_r, da_l, da_a)
    p_new = _propagate(p, f_x, f_y, f_th)
    # Wheel noise through G (true rim travel of wheel i = C_i u_i + n_i), on the pose block.
    floor2 = noise.wheel_floor_m * noise.wheel_floor_m
    q_r = noise.wheel_noise_m * abs(d_r) + floor2
    q_l = noise.wheel_noise_m * abs(d_l) + floor2
    gx_r, gx_l = 0.5 * c - hs * sn * inv_2la, 0.5 * c + hs * sn * inv_2la
    gy_r, gy_l = 0.5 * sn + hs * c * inv_2la, 0.5 * sn - hs * c * inv_2la
    gt_r, gt_l = inv_2la * q_r, -inv_2la * q_l  # (d theta / d n_i) q_i
    row_x, row_y, row_t = p_new[0], p_new[1], p_new[2]
    row_x[0] += gx_r * gx_r * q_r + gx_l * gx_l * q_l
    row_y[1] += gy_r * gy_r * q_r + gy_l * gy_l * q_l
    row_t[2] += inv_2la * (gt_r - gt_l)
    v = gx_r * gy_r * q_r + gx_l * gy_l * q_l
    row_x[1] += v
    row_y[0] += v
    v = gx_r * gt_r + gx_l * gt_l
    row_x[2] += v
    row_t[0] += v
    v = gy_r * gt_r + gy_l * gt_l
    row_y[2] += v
    row_t[1] += v
    # Parameter random walk, scaled by the distance rolled (nothing drifts while parked).
    dist = 0.5 * (abs(d_r) + abs(d_l))
    q_c = noise.multiplier_walk_per_sqrt_m * noise.multiplier_walk_per_sqrt_m * dist
    p_new[CR][CR] += q_c
    p_new[CL][CL] += q_c
    p_new[LA][LA] += noise.track_walk_m_per_sqrt_m * noise.track_walk_m_per_sqrt_m * dist
    return x_new, p_new


def _propagate(p: Matrix, f_x: tuple[float, float, float, float], f_y: tuple[float, float, float, float],
               f_th: tuple[float, float, float]) -> Matrix:
    """F P F^T for F = I except row x = e_x + (0, 0, f_x...), row y = e_y + (0, 0, f_y...), and
    row theta = e_theta + (0, 0, 0, f_th...) (entries in the columns theta, C_r, C_l, l_a)."""
    p0, p1, p2, p3, p4, p5 = p
    x2, x3, x4, x5 = f_x
    y2, y3, y4, y5 = f_y
    t3, t4, t5 = f_th
    # A = F P, rows x, y, theta (the parameter rows of F P are those of P).
    a0 = [v0 + x2 * v2 + x3 * v3 + x4 * v4 + x5 * v5 for v0, v2, v3, v4, v5 in zip(p0, p2, p3, p4, p5, strict=True)]
    a1 = [v1 + y2 * v2 + y3 * v3 + y4 * v4 + y5 * v5 for v1, v2, v3, v4, v5 in zip(p1, p2, p3, p4, p5, strict=True)]
    a2 = [v2 + t3 * v3 + t4 * v4 + t5 * v5 for v2, v3, v4, v5 in zip(p2, p3, p4, p5, strict=True)]
    # P' = A F^T: the pose block, then the pose/parameter columns (those of A).
    b00 = a0[0] + x2 * a0[2] + x3 * a0[3] + x4 * a0[4] + x5 * a0[5]
    b01 = a0[1] + y2 * a0[2] + y3 * a0[3] + y4 * a0[4] + y5 * a0[5]
    b02 = a0[2] + t3 * a0[3] + t4 * a0[4] + t5 * a0[5]
    b11 = a1[1] + y2 * a1[2] + y3 * a1[3] + y4 * a1[4] + y5 * a1[5]
    b12 = a1[2] + t3 * a1[3] + t4 * a1[4] + t5 * a1[5]
    b22 = a2[2] + t3 * a2[3] + t4 * a2[4] + t5 * a2[5]
    return [
        [b00, b01, b02, a0[3], a0[4], a0[5]],
        [b01, b11, b12, a1[3], a1[4], a1[5]],
        [b02, b12, b22, a2[3], a2[4], a2[5]],
        [a0[3], a1[3], a2[3], p3[3], p3[4], p3[5]],
        [a0[4], a1[4], a2[4], p4[3], p4[4], p4[5]],
        [a0[5], a1[5], a2[5], p5[3], p5[4], p5[5]],
    ]


@dataclass(slots=True)
class Innovation:
    """A fix against the state: residual nu, its covariance S (with R), P H^T columns, d2 = nu^T S^-1 nu."""

    nu: list[float]
    s: Matrix
    s_inv: Matrix
    pht: list[list[float]]  # column b of P H^T as a 6-list
    d2: float

    @property
    def dof(self) -> int:
        return len(self.nu)


def innovation(
    x: list[float],
    p: Matrix,
    z: tuple[float, float, float | None],
    var_xy_m2: float,
    var_theta_rad2: float | None,
    lever_arm_m: tuple[float, float],
    yaw_offset_rad: float,
) -> Innovation:
    """The innovation of fix z = (x_m, y_m, theta_rad or None); the heading row only with var_theta."""
    th = x[2]
    c, sn = math.cos(th), math.sin(th)
    dx, dy = lever_arm_m
    h02 = -dx * sn - dy * c
    h12 = dx * c - dy * sn
    p2 = p[2]
    c0 = [u + h02 * w for u, w in zip(p[0], p2, strict=False)]  # P H^T columns (P is symmetric: column k = row k)
    c1 = [u + h12 * w for u, w in zip(p[1], p2, strict=False)]
    s00 = c0[0] + h02 * c0[2] + var_xy_m2
    s01 = c1[0] + h02 * c1[2]
    s11 = c1[1] + h12 * c1[2] + var_xy_m2
    nu = [z[0] - (x[0] + dx * c - dy * sn), z[1] - (x[1] + dx * sn + dy * c)]
    if z[2] is None or var_theta_rad2 is None:
        s_mat = [[s00, s01], [s01, s11]]
        s_inv = _inverse2(s_mat)
        pht = [c0, c1]
    else:
        c2 = list(p2)
        s02 = c2[0] + h02 * c2[2]
        s12 = c2[1] + h12 * c2[2]
        s22 = c2[2] + var_theta_rad2
        nu.append(wrap_to_pi(z[2] - yaw_offset_rad - th))
        s_mat = [[s00, s01, s02], [s01, s11, s12], [s02, s12, s22]]
        s_inv = _inverse3(s_mat)
        pht = [c0, c1, c2]
    m = len(nu)
    d2 = sum(nu[i] * s_inv[i][j] * nu[j] for i in range(m) for j in range(m))
    return Innovation(nu, s_mat, s_inv, pht, d2)


def update(
    x: list[float], p: Matrix, inn: Innovation, *, update_multipliers: bool, update_track: bool
) -> tuple[list[float], Matrix]:
    """The state and covariance after the fix (new lists); frozen parameters get a zero gain row.

    With gain columns k_a, P H^T columns c_a and v_a = (K S)[:, a], the Joseph form is
    P' = P - sum_a (k_a c_a^T - (v_a - c_a) k_a^T)   (v_a = c_a for the optimal gain).
    """
    m = inn.dof
    s_inv, s_mat, cols, nu = inn.s_inv, inn.s, inn.pht, inn.nu
    gains = [[sum(c[i] * s_inv[b][a] for b, c in enumerate(cols)) for i in range(6)] for a in range(m)]
    frozen = ((CR, CL) if not update_multipliers else ()) + ((LA,) if not update_track else ())
    for k in gains:
        for i in frozen:
            k[i] = 0.0
    x_new = list(x)
    for k, n_a in zip(gains, nu, strict=False):
        x_new = [xi + ki * n_a for xi, ki in zip(x_new, k, strict=False)]
    # e_a = v_a - c_a: non-zero only in the frozen rows (zero when nothing is frozen).
    extra = [[sum(k[i] * s_mat[b][a] for b, k in enumerate(gains)) - cols[a][i] for i in range(6)] for a in range(m)]
    p_new = [list(row) for row in p]
    for k, c, e in zip(gains, cols, extra, strict=False):
        for i in range(6):
            row, ki, ei = p_new[i], k[i], e[i]
            p_new[i] = [v - ki * cj + ei * kj for v, cj, kj in zip(row, c, k, strict=False)]
    for i in range(6):  # symmetric by construction, up to rounding: mirror the upper triangle
        row = p_new[i]
        for j in range(i + 1, 6):
            p_new[j][i] = row[j]
    return x_new, p_new


def _inverse2(s: Matrix) -> Matrix:
    a, b, d = s[0][0], s[0][1], s[1][1]
    det = a * d - b * b
    if not det > 0.0:
        raise ArithmeticError(f"innovation covariance not positive definite (det {det!r})")
    return [[d / det, -b / det], [-b / det, a / det]]


def _inverse3(s: Matrix) -> Matrix:
    (a, b, c), (_, d, e), (_, _, f) = s
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    c11 = a * f - c * c
    c12 = b * c - a * e
    c22 = a * d - b * b
    det = a * c00 + b * c01 + c * c02
    if not (det > 0.0 and a > 0.0 and c22 > 0.0):
        raise ArithmeticError(f"innovation covariance not positive definite (det {det!r})")
    return [[c00 / det, c01 / det, c02 / det], [c01 / det, c11 / det, c12 / det], [c02 / det, c12 / det, c22 / det]]


def chi2_quantile(probability: float, dof: int) -> float:
    """The chi-square quantile for 1, 2 or 3 degrees of freedom (e.g. 13.816 for 0.999, 2 dof)."""
    if not 0.0 < probability < 1.0:
        raise ValueError(f"probability: expected a number in (0, 1), got {probability!r}")
    if dof == 2:
        return -2.0 * math.log1p(-probability)
    if dof not in (1, 3):
        raise ValueError(f"dof: expected 1, 2 or 3, got {dof!r}")

    def cdf(v: float) -> float:
        base = math.erf(math.sqrt(0.5 * v))
        return base if dof == 1 else base - math.sqrt(2.0 * v / math.pi) * math.exp(-0.5 * v)

    lo, hi = 0.0, 1.0
    while cdf(hi) < probability:
        hi *= 2.0
    for _ in range(200):  # bisection to float precision
        mid = 0.5 * (lo + hi)
        if cdf(mid) < probability:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-13 * hi:
            break
    return 0.5 * (lo + hi)
