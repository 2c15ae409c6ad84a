"""A simulator twin of a robot: its config with a `sim` section holding each wheel's identified dynamics.

`sim.<wheel>_motor_time_constant_s` and `sim.<wheel>_motor_delay_s` (the wheel's own dead time:
the simulated pipeline adds the loop's latency by itself) per identified wheel. Without a `sim`
section one is made with the wheel radii the config believes (the truth of a twin is the best
knowledge of the robot); an existing one keeps its other keys. The gain is not modelled by the
simulator's motor (its wheels reach their command): a gain far from 1 is reported, not copied.
Pure: a document in, a new document out (the input is not changed).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any

from wmr_drive.tools.identify.fit import WheelDynamicsFit

__all__ = ["DECIMALS", "twin_config"]

DECIMALS = 4  # 0.1 ms: far below what a 10 ms loop can tell apart, and a readable YAML


def _believed_radii(doc: Mapping[str, Any]) -> dict[str, float]:
    robot = doc.get("robot")
    if not isinstance(robot, Mapping) or not isinstance(robot.get("wheel_radius_m"), int | float):
        return {}
    radius = float(robot["wheel_radius_m"])
    out = {}
    for wheel in ("right", "left"):
        multiplier = robot.get(f"{wheel}_radius_multiplier", 1.0)
        scale = float(multiplier) if isinstance(multiplier, int | float) else 1.0
        out[f"{wheel}_wheel_radius_m"] = round(radius * scale, 6)
    return out


def twin_config(config_doc: Mapping[str, Any], dynamics: Mapping[str, WheelDynamicsFit]) -> dict[str, Any]:
    """`config_doc` (a parsed config YAML) with a `sim` section holding `dynamics` per wheel
    ("right", "left"; a wheel not given keeps what the section says) [s]."""
    doc = copy.deepcopy(dict(config_doc))
    existing = doc.get("sim")
    sim: dict[str, Any] = dict(existing) if isinstance(existing, Mapping) else _believed_radii(doc)
    for wheel, fit in dynamics.items():
        if wheel not in ("right", "left"):
            raise ValueError(f"dynamics: expected the wheels right and left, got {wheel!r}")
        sim[f"{wheel}_motor_time_constant_s"] = round(fit.time_constant_s, DECIMALS)
        sim[f"{wheel}_motor_delay_s"] = round(fit.delay_s, DECIMALS)
    doc["sim"] = sim
    return doc
