"""The simulated robot's physics: two driven wheels on a rigid body, with ground truth.

Each wheel has its own true radius (a worn wheel is one value), an optional dead time and
first-order motor velocity lag, a gear ratio and an encoder with finite counts per motor revolution, optional
slip and a constant speed loss (the paper's "external error"). Commands are held constant over
a step (zero-order hold) and the body moves along the exact arc of that step.

Units: lengths m, angles rad, wheel speeds rad/s at the wheel (after the gear), times s.
Wheel motion is integrated exactly (exponential solution of the lag) and the body follows the
exact arc for the step's mean wheel speeds. The track half-width is the true one (it may differ
from what the robot's config believes). An optional `Ground` (sim_bus.ground) adds random slip
noise and timed slip events between the rim and the ground; the encoders never see it.

Dead time (`motor_delay_s`): the wheel responds to the command given `motor_delay_s` earlier (a
pure transport delay before the lag). A command change at plant time t takes effect at exactly
t + motor_delay_s: the step that holds that instant is split there. 0 (the default) keeps the
undelayed path bit for bit.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from sim_bus.ground import Ground, GroundParams

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True, slots=True)
class WheelParams:
    """The true, physical properties of one wheel and its motor."""

    radius_m: float = 0.11
    motor_time_constant_s: float = 0.0  # 0: the wheel follows its command instantly
    gear_ratio: float = 1.0  # motor turns per wheel turn
    encoder_counts_per_rev: int = 0  # counts per motor revolution; 0: exact (unquantised)
    slip_fraction: float = 0.0  # 0..1: share of the rim speed lost to slip on the ground
    speed_loss_rad_s: float = 0.0  # constant loss of wheel speed toward zero (a drag disturbance)
    motor_delay_s: float = 0.0  # dead time between a command and the wheel's first response [s]


_DUE_EPS_S = 1e-9  # a delayed command due within this of a step boundary takes effect there


class _Wheel:
    __slots__ = ("_delayed", "_last_queued_rad_s", "angle_rad", "command_rad_s", "params", "speed_rad_s")

    def __init__(self, params: WheelParams) -> None:
        if not (math.isfinite(params.motor_delay_s) and params.motor_delay_s >= 0.0):
            raise ValueError(f"motor_delay_s must be >= 0, got {params.motor_delay_s}")
        self.params = params
        self.angle_rad = 0.0
        self.speed_rad_s = 0.0
        self.command_rad_s = 0.0  # the command the wheel follows now (with a dead time: the delayed one)
        # With a dead time: (due time [s], command [rad/s]) of every change not yet in effect, oldest first.
        self._delayed: deque[tuple[float, float]] = deque()
        self._last_queued_rad_s = 0.0

    def command(self, wheel_rad_s: float, t_s: float) -> None:
        """The command given at plant time t_s [s]: in effect now, or motor_delay_s later."""
        delay_s = self.params.motor_delay_s
        if delay_s <= 0.0:
            self.command_rad_s = wheel_rad_s
            return
        if wheel_rad_s == self._last_queued_rad_s:
            return
        due_s = t_s + delay_s
        queue = self._delayed
        if queue and queue[-1][0] >= due_s - _DUE_EPS_S:
            queue.pop()  # given again at the same instant: the last word counts
        queue.append((due_s, wheel_rad_s))
        self._last_queued_rad_s = wheel_rad_s

    def advance(self, t_s: float, dt_s: float) -> float:
        """Advance from plant time t_s by dt_s, applying the delayed commands that fall due on the way;
        return the mean wheel speed over the step [rad/s]."""
        queue = self._delayed
        if not queue:
            return self.step(dt_s)
        end_s = t_s + dt_s
        now_s = t_s
        travelled_rad = 0.0
        while queue and queue[0][0] <= now_s + _DUE_EPS_S:
            self.command_rad_s = queue.popleft()[1]
        while queue and queue[0][0] < end_s - _DUE_EPS_S:
            due_s, value = queue.popleft()
            travelled_rad += self.step(due_s - now_s) * (due_s - now_s)
            now_s = due_s
            self.command_rad_s = value
            while queue and queue[0][0] <= now_s + _DUE_EPS_S:
                self.command_rad_s = queue.popleft()[1]
        travelled_rad += self.step(end_s - now_s) * (end_s - now_s)
        return travelled_rad / dt_s

    def step(self, dt_s: float) -> float:
        """Advance the wheel by dt_s; return the mean wheel speed over the step [rad/s]."""
        if dt_s <= 0.0:
            return self.speed_rad_s
        p = self.params
        # The speed loss pulls the steady speed toward zero by at most its size.
        cmd = self.command_rad_s
        loss = min(abs(cmd), p.speed_loss_rad_s)
        target = cmd - math.copysign(loss, cmd) if cmd != 0.0 else 0.0
        tau = p.motor_time_constant_s
        w0 = self.speed_rad_s
        if tau <= 0.0:
            w1 = target
            mean = target
        else:
            decay = math.exp(-dt_s / tau)
            w1 = target + (w0 - target) * decay
            # Exact mean of the exponential over the step.
            mean = target + (w0 - target) * tau * (1.0 - decay) / dt_s
        self.speed_rad_s = w1
        self.angle_rad += mean * dt_s
        return mean

    def encoder_counts(self) -> int:
        cpr = self.params.encoder_counts_per_rev
        return math.floor(self.angle_rad * self.params.gear_ratio / TWO_PI * cpr)

    def motor_position_rev(self) -> float:
        """Motor shaft position as the encoder reports it [rev] (quantised when counts are set)."""
        p = self.params
        cpr = p.encoder_counts_per_rev
        if cpr > 0:
            return math.floor(self.angle_rad * p.gear_ratio / TWO_PI * cpr) / cpr  # encoder_counts() / cpr
        return self.angle_rad * p.gear_ratio / TWO_PI

    def encoder_angle_rad(self) -> float:
        """Wheel angle as the encoder sees it [rad]."""
        return self.motor_position_rev() * TWO_PI / self.params.gear_ratio


class Plant:
    """A differential-drive robot. Wheel "right" is wheel 1 of the paper, "left" wheel 2."""

    def __init__(
        self,
        right: WheelParams,
        left: WheelParams,
        track_half_width_m: float,
        pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
        ground: GroundParams | None = None,
    ) -> None:
        if track_half_width_m <= 0.0:
            raise ValueError("track_half_width_m must be > 0")
        self.right = _Wheel(right)
        self.left = _Wheel(left)
        self.track_half_width_m = track_half_width_m
        # None when inactive: the plain path stays bit for bit what it was without a ground model.
        self._ground = Ground(ground) if ground is not None and ground.active else None
        self.x_m, self.y_m, self.theta_rad = pose
        self.t_s = 0.0
        self.v_m_s = 0.0
        self.omega_rad_s = 0.0

    def wheel(self, name: str) -> _Wheel:
        """The wheel "right" or "left"."""
        return self.right if name == "right" else self.left

    @property
    def pose(self) -> tuple[float, float, float]:
        """Ground-truth pose (x_m, y_m, theta_rad), theta unwrapped."""
        return (self.x_m, self.y_m, self.theta_rad)

    def set_pose(self, x_m: float, y_m: float, theta_rad: float) -> None:
        self.x_m, self.y_m, self.theta_rad = x_m, y_m, theta_rad

    def set_wheel_command(self, right_rad_s: float, left_rad_s: float) -> None:
        """Wheel speed commands [rad/s] given now, held until the next call (each in effect after its dead time)."""
        self.right.command(right_rad_s, self.t_s)
        self.left.command(left_rad_s, self.t_s)

    def step(self, dt_s: float) -> None:
        """Advance time by dt_s [s]."""
        if dt_s <= 0.0:
            return
        right, left = self.right, self.left
        w_r = right.advance(self.t_s, dt_s)
        w_l = left.advance(self.t_s, dt_s)
        p_r, p_l = right.params, left.params
        rim_r = w_r * p_r.radius_m * (1.0 - p_r.slip_fraction)
        rim_l = w_l * p_l.radius_m * (1.0 - p_l.slip_fraction)
        if self._ground is not None:
            g = self._ground
            rim_r = g.ground_travel_m("right", rim_r * dt_s, self.t_s, dt_s) / dt_s
            rim_l = g.ground_travel_m("left", rim_l * dt_s, self.t_s, dt_s) / dt_s
        v = 0.5 * (rim_r + rim_l)
        omega = (rim_r - rim_l) / (2.0 * self.track_half_width_m)
        dtheta = omega * dt_s
        th = self.theta_rad
        if abs(dtheta) < 1e-9:
            # Straight-line limit of the arc (second-order accurate in dtheta).
            mid = th + 0.5 * dtheta
            self.x_m += v * dt_s * math.cos(mid)
            self.y_m += v * dt_s * math.sin(mid)
        else:
            radius = v / omega
            self.x_m += radius * (math.sin(th + dtheta) - math.sin(th))
            self.y_m -= radius * (math.cos(th + dtheta) - math.cos(th))
        self.theta_rad = th + dtheta
        self.v_m_s = v
        self.omega_rad_s = omega
        self.t_s += dt_s
