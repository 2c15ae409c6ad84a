"""What every controller shares: gain resolution, the update signature, output bounding.

Controllers turn (pose, reference, tracking errors, wheel measurements) into wheel speed
commands (right, left) [rad/s]; the limiter (wmr_drive.core.limits) is applied afterwards.
Pure: no clock, no I/O; dt is passed in.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import ClassVar

from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.core.tracking import TrackingErrors
from wmr_drive.core.trajectories import Reference, Trajectory

__all__ = ["COMMAND_BOUND_RAD_S", "Controller", "Pose", "bound"]

Pose = tuple[float, float, float]

# Any wheel command is clamped to this magnitude [rad/s] (far above any real limit) so that
# finite inputs always give finite outputs, even when an error is enormous. Non-finite inputs
# never get this far (update() returns NaN for them, for the limiter to fault on).
COMMAND_BOUND_RAD_S = 1.0e6


def bound(value: float, limit: float = COMMAND_BOUND_RAD_S) -> float:
    """`value` clamped to [-limit, limit]; inf becomes +-limit, NaN stays NaN."""
    if value > limit:
        return limit
    if value < -limit:
        return -limit
    return value


class Controller(ABC):
    """Base of the tracking laws.

    Subclasses set `name`, `DEFAULT_GAINS` (the paper's values, by the paper's symbols) and
    implement `update`. `feedforward` adds the reference (v_r, omega_r) to the feedback law;
    None takes the controller's `DEFAULT_FEEDFORWARD` (on for `proposed` only).
    """

    __slots__ = ("_gains", "feedforward", "geometry")

    name: ClassVar[str] = ""
    DEFAULT_GAINS: ClassVar[Mapping[str, float]] = {}
    DEFAULT_FEEDFORWARD: ClassVar[bool] = False

    def __init__(
        self, geometry: DiffDriveGeometry, gains: Mapping[str, float] | None = None, *,
        feedforward: bool | None = None,
    ) -> None:
        self.geometry = geometry
        self.feedforward = self.DEFAULT_FEEDFORWARD if feedforward is None else bool(feedforward)
        self._gains = self.resolve_gains(gains or {})
        self._configure()

    @abstractmethod
    def _configure(self) -> None:
        """Hook for subclasses: cache gains as attributes (called once from __init__)."""

    @classmethod
    def resolve_gains(cls, gains: Mapping[str, float]) -> dict[str, float]:
        """The defaults overridden by `gains`; ValueError names an unknown symbol or a bad value."""
        resolved = dict(cls.DEFAULT_GAINS)
        for symbol, value in gains.items():
            if symbol not in resolved:
                raise ValueError(
                    f"gains.{symbol}: not a gain of controller {cls.name!r} "
                    f"(expected any of {', '.join(cls.DEFAULT_GAINS)})"
                )
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f"gains.{symbol}: expected a finite number >= 0, got {value!r}")
            if value < 0.0:
                raise ValueError(f"gains.{symbol}: expected a finite number >= 0, got {value!r}")
            resolved[symbol] = float(value)
        return resolved

    @property
    def gains(self) -> dict[str, float]:
        """The gains in use, by symbol (a copy)."""
        return dict(self._gains)

    def start(self, trajectory: Trajectory, pose: Pose, right_angle_rad: float, left_angle_rad: float) -> None:
        """A trajectory starts now from `pose` with these wheel angles [rad]: reset internal state."""
        del trajectory, pose, right_angle_rad, left_angle_rad

    def update(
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
        """One control period of dt_s [s]: wheel speed commands (right, left) [rad/s].

        Any non-finite input gives (NaN, NaN) without touching the controller's state, so the
        limiter faults (zero and stop) instead of an infinite error being clamped into a
        full-speed command. Finite inputs always give finite outputs.
        """
        isfinite = math.isfinite
        if not (
            isfinite(dt_s)
            and isfinite(pose[0])
            and isfinite(pose[1])
            and isfinite(pose[2])
            and isfinite(ref.x_m)
            and isfinite(ref.y_m)
            and isfinite(ref.theta_rad)
            and isfinite(ref.v_m_s)
            and isfinite(ref.omega_rad_s)
            and isfinite(ref.a_m_s2)
            and isfinite(ref.alpha_rad_s2)
            and isfinite(errors.along_track_m)
            and isfinite(errors.cross_track_m)
            and isfinite(errors.heading_rad)
            and isfinite(right_angle_rad)
            and isfinite(left_angle_rad)
            and isfinite(right_speed_rad_s)
            and isfinite(left_speed_rad_s)
        ):
            return (math.nan, math.nan)
        return self._law(dt_s, pose, ref, errors, right_angle_rad, left_angle_rad, right_speed_rad_s, left_speed_rad_s)

    @abstractmethod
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
        """The control law proper; all inputs are finite here."""

    def notify_applied(self, right_rad_s: float, left_rad_s: float) -> None:
        """The commands [rad/s] actually sent after limiting (stateless laws ignore it)."""
        del right_rad_s, left_rad_s

    def _wheels(self, v_m_s: float, omega_rad_s: float) -> tuple[float, float]:
        right, left = self.geometry.inverse(v_m_s, omega_rad_s)
        return (bound(right), bound(left))
