"""The unit of a value from its name: the project names every quantity with its unit as a suffix."""

from __future__ import annotations

# Longest first: `_rad_s2` before `_rad_s` before `_s`.
_SUFFIXES = (
    ("_rad_s2", "rad/s²"), ("_m_s2", "m/s²"), ("_rad_s", "rad/s"), ("_m_s", "m/s"), ("_rev_s", "rev/s"),
    ("_hz", "Hz"), ("_ms", "ms"), ("_us", "µs"), ("_rad", "rad"), ("_deg", "°"), ("_rev", "rev"),
    ("_m", "m"), ("_s", "s"), ("_a", "A"), ("_v", "V"),
)


def unit_of(name: str) -> str:
    """The unit named by `name`'s suffix (``wheel_radius_m`` -> ``m``), or "" for none."""
    lowered = name.lower()
    for suffix, unit in _SUFFIXES:
        if lowered.endswith(suffix):
            return unit
    return ""
