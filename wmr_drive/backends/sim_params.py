"""The `sim` section as the simulator's plain parameters (wheels and faults), shared by every backend."""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from wmr_drive.config.base import ConfigError, WheelName
from wmr_drive.config.sim import WheelTruth, wiring_truth

if TYPE_CHECKING:  # the simulator is imported when a simulated robot is built, never for real drives
    from sim_bus.faults import FaultParams
    from sim_bus.ground import GroundParams
    from sim_bus.plant import WheelParams
    from sim_bus.pose_fixes import PoseFixParams
    from wmr_drive.backends.base import FixPublishing
    from wmr_drive.config import Config, SimConfig
    from wmr_drive.config.sim import PoseFixesConfig


def sim_wheel_params(sim: SimConfig, wheel: WheelName, gear_ratio: float, encoder_counts_per_rev: int) -> WheelParams:
    """The simulated wheel `wheel`: its true radius, dead time, motor lag, slip and drag from `sim`.

    gear_ratio: the true motor turns per wheel turn (sim_wiring); encoder_counts_per_rev: per
    motor turn, 0 exact. The right_/left_ dead time and time constant override the shared ones.
    """
    from sim_bus.plant import WheelParams

    right = wheel == "right"
    tau_s = sim.right_motor_time_constant_s if right else sim.left_motor_time_constant_s
    delay_s = sim.right_motor_delay_s if right else sim.left_motor_delay_s
    return WheelParams(
        radius_m=sim.right_wheel_radius_m if right else sim.left_wheel_radius_m,
        motor_time_constant_s=sim.motor_time_constant_s if tau_s is None else tau_s,
        motor_delay_s=sim.motor_delay_s if delay_s is None else delay_s,
        gear_ratio=gear_ratio,
        encoder_counts_per_rev=encoder_counts_per_rev,
        slip_fraction=sim.right_slip_fraction if right else sim.left_slip_fraction,
        speed_loss_rad_s=sim.right_speed_loss_rad_s if right else sim.left_speed_loss_rad_s,
    )


def sim_wiring(cfg: Config, sim: SimConfig) -> dict[WheelName, WheelTruth]:
    """`sim.wiring` resolved against `drives`: per wheel, the configured drive that really turns it
    (its node_id or address and channel), the true direction and gear ratio (ConfigError naming the key)."""
    try:
        return wiring_truth(sim.wiring, {"right": cfg.drives.right, "left": cfg.drives.left})
    except ValueError as exc:  # load() checked it already; a config built in code may not have been
        raise ConfigError(str(exc)) from None


def sim_fault_params(sim: SimConfig) -> FaultParams:
    """`sim.faults` as the simulator's initial fault settings (all switchable at run time)."""
    from sim_bus.faults import FaultParams

    f = sim.faults
    return FaultParams(
        drop_fraction=f.drop_fraction,
        delay_s=f.delay_s,
        silence=frozenset(f.silence),
        deaf=frozenset(f.deaf),
        error=frozenset(f.error),
        bus_stopped=f.bus_stopped,
        corrupt_fraction=f.corrupt_fraction,
        corrupt_mode=f.corrupt_mode,
    )


def sim_track_half_width_m(cfg: Config, sim: SimConfig) -> float:
    """The plant's true half track [m]: sim.track_half_width_m, else the believed robot.track_half_width_m."""
    return sim.track_half_width_m if sim.track_half_width_m is not None else cfg.robot.track_half_width_m


def sim_ground_params(sim: SimConfig) -> GroundParams:
    """Slip noise (sim.slip_noise_m, seeded by sim.seed) and the timed slip events of sim.faults."""
    from sim_bus.ground import GroundParams, SlipEvent

    events = tuple(SlipEvent(e.wheel, e.start_s, e.duration_s, e.fraction) for e in sim.faults.slip_events)
    return GroundParams(slip_noise_m=sim.slip_noise_m, slip_events=events, seed=sim.seed)


def sim_pose_fix_params(sim: SimConfig) -> PoseFixParams | None:
    """`sim.pose_fixes` as the simulated fix source's parameters (seeded by sim.seed), or None."""
    f = sim.pose_fixes
    if f is None:
        return None
    try:
        return _pose_fix_params(f, sim.seed)
    except ValueError as exc:  # the rules across fields (stop after start)
        raise ConfigError(f"sim.{exc}") from None


def _pose_fix_params(f: PoseFixesConfig, seed: int) -> PoseFixParams:
    import math

    from sim_bus.pose_fixes import FrameShift, PoseFixParams

    fs = f.frame_shift
    shift = None if fs is None else FrameShift(fs.at_s, fs.x_m, fs.y_m, fs.theta_rad)
    return PoseFixParams(
        rate_hz=f.rate_hz, sigma_xy_m=f.sigma_xy_m, sigma_theta_rad=f.sigma_theta_rad, latency_s=f.latency_s,
        jitter_s=f.jitter_s, clock_offset_s=f.clock_offset_s, outlier_fraction=f.outlier_fraction,
        outlier_m=f.outlier_m, start_s=f.start_s, stop_s=math.inf if f.stop_s is None else f.stop_s,
        lever_arm_m=f.lever_arm_m, frame_scale=f.frame_scale, phase_s=f.phase_s, std_xy_m=f.std_xy_m,
        std_theta_rad=f.std_theta_rad, source=f.source, seed=seed, first_offset_m=f.first_offset_m,
        first_offset_count=f.first_offset_count, frame_shift=shift,
    )


def fixes_on_monotonic(take: Callable[[], list[Any]], offset_s: Callable[[], float | None]) -> Callable[[], list[Any]]:
    """take() (a simulated robot's take_fixes) with the stamps moved from simulated time to the
    monotonic clock: + offset_s() [s], the monotonic time of simulated t = 0 (None: not started)."""

    def take_fixes() -> list[Any]:
        offset = offset_s()
        if offset is None:
            return []
        return [replace(f, t_capture_s=f.t_capture_s + offset, t_release_s=f.t_release_s + offset,
                        true_capture_s=f.true_capture_s + offset) for f in take()]

    return take_fixes


def fix_publishing(publish: FixPublishing | None, has_fixes: bool, take: Callable[[], list[Any]],
                   offset_s: Callable[[], float | None]) -> AbstractContextManager[object]:
    """`wmr-drive sim`: publish_fixes entered with take() on the monotonic clock (fixes_on_monotonic),
    or nothing without a publisher or a fix source."""
    if publish is None or not has_fixes:
        return nullcontext()
    return publish(fixes_on_monotonic(take, offset_s))
