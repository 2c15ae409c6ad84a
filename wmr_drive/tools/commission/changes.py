"""The corrections as a flat mapping of dotted config keys, and applying them to a config document (pure).

A drive's identity (which electronics it is: `node_id` on CAN, `port`/`address`/`channel` of a
RoboClaw) is what a swapped pair exchanges; everything else under `drives.<wheel>` (gear ratio,
encoder counts) belongs to the wheel's motor and gearbox and stays. A wheel's `direction` is the
sign of the motor command that rolls it forward: the drive that turns it, its configured
direction, times the sign it was seen turning.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from typing import Any

from wmr_drive.tools.commission.findings import DriveRole

__all__ = ["IDENTITY_KEYS", "apply_changes", "gear_changes", "track_change", "wiring_changes"]

# Per drive type, the keys that name the electronics (swapped with a swapped pair).
IDENTITY_KEYS: dict[str, tuple[str, ...]] = {
    "odrive": ("node_id",),
    "cia402": ("node_id",),
    "roboclaw": ("port", "address", "channel"),
}
# Changes smaller than this fraction are noise, not findings (a scale or a track) [-].
MIN_RELATIVE_CHANGE = 0.01


def _identity_keys(drive: Mapping[str, Any]) -> tuple[str, ...]:
    kind = str(drive.get("type", "odrive"))
    keys = IDENTITY_KEYS.get(kind)
    if keys is None:
        raise ValueError(f"drives: unknown drive type {kind!r} (known: {', '.join(IDENTITY_KEYS)})")
    return keys


def wiring_changes(roles: tuple[DriveRole, DriveRole], drives: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The changes that make `drives.<wheel>` the drive that turns that wheel, forward when told forward.

    roles: one per configured drive (right first), a consistent mapping (each wheel once);
    drives: the config's `drives` section as plain data (each with `type` and `direction`).
    Only keys whose value changes are returned.
    """
    by_wheel = {role.wheel: role for role in roles}
    if sorted(by_wheel) != ["left", "right"]:
        raise ValueError(f"wiring_changes: each wheel must be turned by exactly one drive, got {roles}")
    changes: dict[str, Any] = {}
    for wheel in ("right", "left"):
        role = by_wheel[wheel]
        source = drives[role.drive]
        target = drives[wheel]
        if role.drive != wheel:
            for key in _identity_keys(source):
                if key in source and source.get(key) != target.get(key):
                    changes[f"drives.{wheel}.{key}"] = source[key]
        direction = int(source.get("direction", 1)) * role.sign
        if direction != int(target.get("direction", 1)):
            changes[f"drives.{wheel}.direction"] = direction
    return changes


def gear_changes(scales: Mapping[str, float], roles: tuple[DriveRole, DriveRole],
                 drives: Mapping[str, Mapping[str, Any]], robot: Mapping[str, Any]) -> dict[str, Any]:
    """The gear ratios that make each wheel's travel per command match what was measured.

    scales: per configured drive, the wheel's true travel over the commanded travel (the wheel it
    really turns); the command used the drive's configured gear and its wheel's radius (R times
    robot.<drive>_radius_multiplier). A gear ratio error and a radius error look alike (both are
    travel per motor turn): the gear ratio of the wheel is corrected, the radius is left as it is.
    """
    changes: dict[str, Any] = {}
    for role in roles:
        scale = scales[role.drive]
        if not (math.isfinite(scale) and scale > 0.0):
            raise ValueError(f"gear_changes: the {role.drive} drive's scale must be > 0, got {scale}")
        gear_drive = float(drives[role.drive].get("gear_ratio", 1.0))
        c_drive = float(robot.get(f"{role.drive}_radius_multiplier", 1.0))
        c_wheel = float(robot.get(f"{role.wheel}_radius_multiplier", 1.0))
        gear_new = gear_drive * c_wheel / (scale * c_drive)
        gear_wheel = float(drives[role.wheel].get("gear_ratio", 1.0))
        if abs(gear_new / gear_wheel - 1.0) > MIN_RELATIVE_CHANGE:
            changes[f"drives.{role.wheel}.gear_ratio"] = round(gear_new, 5)
    return changes


def track_change(track_half_width_m: float, robot: Mapping[str, Any]) -> dict[str, Any]:
    """robot.track_half_width_m when the measured one differs by more than MIN_RELATIVE_CHANGE."""
    configured = float(robot["track_half_width_m"])
    if abs(track_half_width_m / configured - 1.0) > MIN_RELATIVE_CHANGE:
        return {"robot.track_half_width_m": round(track_half_width_m, 5)}
    return {}


def apply_changes(doc: Mapping[str, Any], changes: Mapping[str, Any]) -> dict[str, Any]:
    """A deep copy of the config document with each dotted key set (a missing section is made);
    KeyError naming a key whose parent is not a mapping."""
    out: dict[str, Any] = copy.deepcopy(dict(doc))
    for dotted, value in changes.items():
        keys = dotted.split(".")
        node: Any = out
        for i, key in enumerate(keys[:-1]):
            child = node.setdefault(key, {})
            if not isinstance(child, dict):
                raise KeyError(f"{dotted}: {'.'.join(keys[: i + 1])} is not a section of the config")
            node = child
        node[keys[-1]] = value
    return out
