"""How one emulated CiA 402 drive is wired to its wheel, and which dictionary it is built from."""

from __future__ import annotations

from dataclasses import dataclass

from sim_bus.cia402.constants import EMCY_OVER_CURRENT
from sim_bus.mounting import check_gear_and_direction


@dataclass(frozen=True, slots=True)
class Cia402Mount:
    """How one emulated CiA 402 drive is wired to its wheel, and its dictionary."""

    node_id: int
    eds_path: str  # the EDS the drive's dictionary is built from (the host's, normally)
    gear_ratio: float = 1.0  # motor turns per wheel turn
    direction: int = 1  # +1/-1: motor rev = direction * gear_ratio * wheel rev
    counts_per_rev: int = 4096  # position units per motor turn
    fault_emcy_code: int = EMCY_OVER_CURRENT  # EMCY code of an injected error

    def __post_init__(self) -> None:
        if not 1 <= self.node_id <= 127:
            raise ValueError(f"CANopen node_id must be 1..127, got {self.node_id}")
        check_gear_and_direction(self.gear_ratio, self.direction)
        if self.counts_per_rev < 1:
            raise ValueError(f"counts_per_rev must be >= 1, got {self.counts_per_rev}")
