"""Config sections of the simulator's calibration truth: slip events and the simulated pose-fix source.

Part of the `sim` schema (wmr_drive.config.SimConfig): `sim.faults.slip_events` and
`sim.pose_fixes`. Plain msgspec structs; the backends map them onto sim_bus's own parameter
types (wmr_drive/backends/sim_params.py), so the simulator never imports the config.
"""

from __future__ import annotations

from typing import Annotated

import msgspec

from wmr_drive.config_base import Section, WheelName

SimSeconds = Annotated[float, msgspec.Meta(ge=0.0, le=1.0e6, description="s, simulated time")]


class SlipEventConfig(Section, frozen=True):
    """One wheel loses `fraction` of its ground travel from start_s for duration_s (a patch of ice)."""

    wheel: WheelName
    start_s: SimSeconds
    duration_s: Annotated[float, msgspec.Meta(gt=0.0, le=1.0e6, description="s")]
    fraction: Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]


_Offset = Annotated[float, msgspec.Meta(ge=-1.0e4, le=1.0e4, description="m, in the fix frame")]


class FrameShiftConfig(Section, frozen=True):
    """From simulated time at_s on, every fix in a frame rotated by theta_rad about the origin, then moved."""

    at_s: SimSeconds
    x_m: _Offset = 0.0
    y_m: _Offset = 0.0
    theta_rad: Annotated[float, msgspec.Meta(ge=-10.0, le=10.0)] = 0.0


class PoseFixesConfig(Section, frozen=True):
    """A simulated external pose reference fed by ground truth (sim_bus/pose_fixes.py).

    In `simulate` each fix reaches the control loop through ControlCore.submit_fix at its arrival
    time; in `run` with the embedded simulator it is published as JSON on `<prefix>/fix` over Zenoh,
    the key a real source uses.
    """

    rate_hz: Annotated[float, msgspec.Meta(gt=0.0, le=1000.0)] = 5.0
    sigma_xy_m: Annotated[float, msgspec.Meta(ge=0.0, le=100.0)] = 0.01  # true noise per axis
    sigma_theta_rad: Annotated[float, msgspec.Meta(ge=0.0, le=10.0)] | None = None  # None: no heading
    latency_s: Annotated[float, msgspec.Meta(ge=0.0, le=10.0)] = 0.1  # capture to arrival
    jitter_s: Annotated[float, msgspec.Meta(ge=0.0, le=10.0)] = 0.0  # arrival +- U(jitter)
    clock_offset_s: Annotated[float, msgspec.Meta(ge=-3600.0, le=3600.0)] = 0.0  # source clock - true
    outlier_fraction: Annotated[float, msgspec.Meta(ge=0.0, le=1.0)] = 0.0
    outlier_m: Annotated[float, msgspec.Meta(ge=0.0, le=1000.0)] = 0.5  # outlier displacement [m]
    start_s: SimSeconds = 0.0  # first capture (simulated time)
    stop_s: Annotated[float, msgspec.Meta(gt=0.0, le=1.0e6)] | None = None  # None: never stops
    lever_arm_m: tuple[float, float] = (0.0, 0.0)  # the marker in the robot frame (x forward, y left)
    frame_scale: Annotated[float, msgspec.Meta(gt=0.5, lt=2.0)] = 1.0  # the reference frame's scale error
    phase_s: Annotated[float, msgspec.Meta(ge=0.0, le=10.0)] = 0.0  # capture offset to the control ticks
    std_xy_m: Annotated[float, msgspec.Meta(gt=0.0, le=100.0)] | None = None  # reported; None: the true
    std_theta_rad: Annotated[float, msgspec.Meta(gt=0.0, le=10.0)] | None = None  # reported; None: the true
    source: Annotated[str, msgspec.Meta(max_length=64)] = "sim"
    first_offset_m: tuple[_Offset, _Offset] = (0.0, 0.0)  # the first first_offset_count fixes moved by it [m]
    first_offset_count: Annotated[int, msgspec.Meta(ge=0, le=1_000_000)] = 0
    frame_shift: FrameShiftConfig | None = None  # None: the fix frame never moves

    def __post_init__(self) -> None:
        # A window that ends before it starts would give no fix at all, silently.
        if self.stop_s is not None and not self.start_s < self.stop_s:
            raise ValueError(f"stop_s: expected more than start_s ({self.start_s}), got {self.stop_s}")
