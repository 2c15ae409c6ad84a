"""The `sim` section as the simulator's plain parameters (wheels and faults), shared by every backend."""

from __future__ import annotations

from typing import TYPE_CHECKING

from wmr_drive.config_base import WheelName

if TYPE_CHECKING:  # the simulator is imported when a simulated robot is built, never for real drives
    from sim_bus.faults import FaultParams
    from sim_bus.plant import WheelParams
    from wmr_drive.config import SimConfig


def sim_wheel_params(sim: SimConfig, wheel: WheelName, gear_ratio: float, encoder_counts_per_rev: int) -> WheelParams:
    """The simulated wheel `wheel`: its true radius, motor lag, slip and drag from `sim`.

    gear_ratio: motor turns per wheel turn; encoder_counts_per_rev: per motor turn, 0 exact.
    """
    from sim_bus.plant import WheelParams

    right = wheel == "right"
    return WheelParams(
        radius_m=sim.right_wheel_radius_m if right else sim.left_wheel_radius_m,
        motor_time_constant_s=sim.motor_time_constant_s,
        gear_ratio=gear_ratio,
        encoder_counts_per_rev=encoder_counts_per_rev,
        slip_fraction=sim.right_slip_fraction if right else sim.left_slip_fraction,
        speed_loss_rad_s=sim.right_speed_loss_rad_s if right else sim.left_speed_loss_rad_s,
    )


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
