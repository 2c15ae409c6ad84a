"""C. The paper's proposed controller (eqs. 15-23): wheel-acceleration law with a wheel-travel PI.

# spec: docs/controllers.md §6C. Per period dt, with d_i = C_i R (phi_i - phi_i(start)):
#   u_1 = (Kp e_t + l_a Ko e_c) / (C1 R),  u_2 = (Kp e_t - l_a Ko e_c) / (C2 R)    (J+M term)
#   (e_c = wrap(theta_c - theta): the heading error to the corrected target below; e_th if Kn = 0)
#   E = (d_1 - d_2) - E_ref                                                          (eq. 20)
#   CVW3 = K3 E + K4 int(E dt)                                                       (eq. 22)
#   alpha_1 = u_1 - CVW3 - K1 w^_1,  alpha_2 = u_2 + CVW3 - K2 w^_2                  (eq. 23)
#   w_cmd_i += alpha_i dt
# Decisions where the spec leaves room (say so when reading the code):
# - Discrete integration: explicit (forward) Euler for both w_cmd and int(E dt), using this
#   period's E and measured wheel speeds w^_i. w_cmd starts from the measured wheel speeds at
#   the first update after start(), so a trajectory started while moving does not jump.
# - compensator "reference" (default): E_ref = 2 l_a (theta_d - theta_0), theta_d unwrapped.
#   compensator "literal": E_ref = 0, and on circles the inner wheel's travel is scaled by
#   eq. 19's (1 + l_a/D) / (1 - l_a/D) (the left wheel on a ccw circle, as eq. 19's C2 with
#   wheel 2 = left; mirrored to the right wheel on cw circles); 1 on every other kind. This
#   factor multiplies the calibration multiplier C_i, it does not replace it. D <= l_a is
#   rejected in start() (eq. 19 is undefined or negative there).
# - Anti-windup: notify_applied() sets w_cmd to the commands the limiter let through, and
#   while the limiter is cutting the output int(E dt) is frozen (conditional integration).
# - Every state is clamped to a finite bound so finite inputs always give finite outputs.
# Repair (issue 16; reasoning, poles and the default of Kn in docs/controllers.md, "The
# proposed controller as shipped"): the orientation loop steers to a corrected heading theta_c = theta_d + delta,
#   delta = atan(Kn e_n v_r / (v_r^2 + V_F^2)),  V_F = LATERAL_FADE_SPEED_M_S,
# and the compensator's reference follows it: E_ref = 2 l_a (theta_c - theta_0). The lateral
# error steers the heading as Kanayama's Ky term does; Kn [1/s] is the rate at which e_n decays
# at cruise (|v_r| >> V_F), the term fades smoothly to 0 at v_r = 0 (a robot at rest cannot
# correct sideways; turning toward the path would only leave a heading error at the hold).
# Both E_ref and the J+M term use theta_c: with theta_d alone, the PI on E would remember the
# starting lateral offset and hold part of it (e_n steady = 2 R K4 c / (Kn-term + 2 R K4)).
# - Feed-forward (on by default for this controller): the steady wheel speed of eq. 23 is
#   (u_i -+ CVW3) / K_i, so the reference wheel speed w_ff,i (from v_r, omega_r by §2) is added
#   to u_i as K_i * w_ff,i, and the reference wheel acceleration (from a_r, alpha_r) is added as
#   itself (alpha_i is a wheel acceleration): w_cmd then follows a speed profile without lag.
#   With the paper's K1 = K2 = 1 the speed part is exactly "add (v_r, omega_r) to v, omega".
# Kn = 0, feedforward off and compensator literal is the paper's law exactly.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import ClassVar

from wmr_drive.core.angles import wrap_to_pi
from wmr_drive.core.controllers.base import COMMAND_BOUND_RAD_S, Controller, Pose, bound
from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.core.tracking import TrackingErrors
from wmr_drive.core.trajectories import Reference, Trajectory

__all__ = ["COMPENSATORS", "LATERAL_FADE_SPEED_M_S", "ProposedController"]

COMPENSATORS = ("reference", "literal")
# |int(E dt)| bound [m s]: far beyond any real use, keeps the state finite.
_INTEGRAL_BOUND = 1.0e6
# A limited command differing from ours by more than this [rad/s] counts as "limited".
_LIMITED_TOL_RAD_S = 1.0e-9
# V_F [m/s]: below about this reference speed the cross-track term fades out (half strength at
# V_F, 96 % at 0.1 m/s, 0 at rest); small enough to act through a whole speed-profile ramp.
LATERAL_FADE_SPEED_M_S = 0.02


class ProposedController(Controller):
    __slots__ = (
        "_integral",
        "_integrate",
        "_k1",
        "_k2",
        "_k3",
        "_k4",
        "_kn",
        "_ko",
        "_kp",
        "_last_e",
        "_left0",
        "_left_scale",
        "_needs_seed",
        "_right0",
        "_right_scale",
        "_started",
        "_theta0",
        "_w_left",
        "_w_right",
        "compensator",
    )

    name: ClassVar[str] = "proposed"
    DEFAULT_GAINS: ClassVar[dict[str, float]] = {
        "Kp": 4.0,
        "Ko": 3.0,
        "K1": 1.0,
        "K2": 1.0,
        "K3": 1.0,
        "K4": 1.0,
        "Kn": 0.4,
    }
    DEFAULT_FEEDFORWARD: ClassVar[bool] = True

    def __init__(
        self,
        geometry: DiffDriveGeometry,
        gains: Mapping[str, float] | None = None,
        *,
        feedforward: bool | None = None,
        compensator: str = "reference",
    ) -> None:
        if compensator not in COMPENSATORS:
            raise ValueError(f"compensator: expected one of {', '.join(COMPENSATORS)}, got {compensator!r}")
        self.compensator = compensator
        super().__init__(geometry, gains, feedforward=feedforward)

    def _configure(self) -> None:
        g = self._gains
        self._kp, self._ko = g["Kp"], g["Ko"]
        self._k1, self._k2, self._k3, self._k4 = g["K1"], g["K2"], g["K3"], g["K4"]
        self._kn = g["Kn"]
        self._started = False
        self._right0 = self._left0 = self._theta0 = 0.0
        self._right_scale = self._left_scale = 1.0
        self._reset_state()

    def _reset_state(self) -> None:
        self._integral = 0.0
        self._last_e = 0.0
        self._integrate = True
        self._w_right = self._w_left = 0.0
        self._needs_seed = True

    @property
    def wheel_travel_error_m(self) -> tuple[float, float]:
        """(E [m], int(E dt) [m s]) as of the last update, for diagnostics."""
        return (self._last_e, self._integral)

    def start(self, trajectory: Trajectory, pose: Pose, right_angle_rad: float, left_angle_rad: float) -> None:
        """Reset integrators; d_i origins are these wheel angles [rad], theta_0 = pose[2] [rad]."""
        right_scale = left_scale = 1.0
        if self.compensator == "literal" and trajectory.circle_radius_m is not None:
            radius = trajectory.circle_radius_m
            la = self.geometry.track_half_width_m
            if not radius > la:  # refused before anything changes: the running trajectory goes on as it was
                raise ValueError(f"compensator literal: circle radius {radius} m must exceed track_half_width_m {la} m")
            ratio = (1.0 + la / radius) / (1.0 - la / radius)  # eq. 19
            if trajectory.circle_direction == "cw":
                right_scale = ratio
            else:
                left_scale = ratio
        self._right_scale, self._left_scale = right_scale, left_scale
        self._right0 = right_angle_rad
        self._left0 = left_angle_rad
        self._theta0 = pose[2]
        self._started = True
        self._reset_state()

    def _law(
        self,
        dt_s: float,
        pose: Pose,
        ref: Reference,
        errors: TrackingErrors,
        right_angle_rad: float,
        left_angle_rad: float,
        right_speed_rad_s: float,
        left_speed_rad_s: float,
    ) -> tuple[float, float]:
        geo = self.geometry
        if not self._started:  # used without start(): start from here
            self._right0, self._left0, self._theta0 = right_angle_rad, left_angle_rad, pose[2]
            self._started = True
        if self._needs_seed:
            self._w_right = bound(right_speed_rad_s)
            self._w_left = bound(left_speed_rad_s)
            self._needs_seed = False
        rr, rl, la = geo.right_radius_m, geo.left_radius_m, geo.track_half_width_m
        v_r = ref.v_m_s
        # Corrected heading target theta_c = theta_d + delta: the lateral error steers the heading.
        delta = math.atan(self._kn * errors.cross_track_m * v_r / (v_r * v_r + LATERAL_FADE_SPEED_M_S**2))
        lin = self._kp * errors.along_track_m
        turn = la * self._ko * wrap_to_pi(errors.heading_rad + delta)
        u_right = (lin + turn) / rr
        u_left = (lin - turn) / rl
        if self.feedforward:
            ff_turn = la * ref.omega_rad_s
            ff_accel_turn = la * ref.alpha_rad_s2
            u_right += (self._k1 * (v_r + ff_turn) + ref.a_m_s2 + ff_accel_turn) / rr
            u_left += (self._k2 * (v_r - ff_turn) + ref.a_m_s2 - ff_accel_turn) / rl
        d_right = rr * (right_angle_rad - self._right0)
        d_left = rl * (left_angle_rad - self._left0)
        if self.compensator == "reference":
            e = (d_right - d_left) - 2.0 * la * (ref.theta_rad + delta - self._theta0)
        else:
            e = self._right_scale * d_right - self._left_scale * d_left
        self._last_e = e
        if self._integrate:
            self._integral = bound(self._integral + e * dt_s, _INTEGRAL_BOUND)
        cvw3 = self._k3 * e + self._k4 * self._integral
        alpha_right = u_right - cvw3 - self._k1 * right_speed_rad_s
        alpha_left = u_left + cvw3 - self._k2 * left_speed_rad_s
        self._w_right = bound(self._w_right + alpha_right * dt_s)
        self._w_left = bound(self._w_left + alpha_left * dt_s)
        return (self._w_right, self._w_left)

    def notify_applied(self, right_rad_s: float, left_rad_s: float) -> None:
        """Anti-windup: continue from the commands [rad/s] actually sent.

        Values outside +-COMMAND_BOUND_RAD_S or non-finite (never from the limiter) make the
        next update restart w_cmd from the measured wheel speeds.
        """
        if not (abs(right_rad_s) <= COMMAND_BOUND_RAD_S and abs(left_rad_s) <= COMMAND_BOUND_RAD_S):
            self._needs_seed = True
            self._integral = 0.0
            return
        limited = (
            abs(right_rad_s - self._w_right) > _LIMITED_TOL_RAD_S or abs(left_rad_s - self._w_left) > _LIMITED_TOL_RAD_S
        )
        self._integrate = not limited
        self._w_right = right_rad_s
        self._w_left = left_rad_s
