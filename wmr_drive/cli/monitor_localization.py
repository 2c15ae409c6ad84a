"""`wmr-drive monitor`: the localization's details a person needs while it happens.

From `status.localization` (and the fix counters in `status.counters`): the mode and what it is
doing (acquiring the first pose, re-acquiring after `lost`, the heading probe), the last
re-acquisition's re-anchoring, and the counters that rose since the previous refresh (the first
refresh, and `--once`, compare with nothing: none rose). The same dict goes into `--json`
(each robot's `localization`), the text table gets one line from it. Pure: dicts in, dicts out.
"""

from __future__ import annotations

from typing import Any

__all__ = ["counters", "localization_line", "localization_view"]

# (the name shown, where it is in status.localization: a key, or fixes.<key>)
_LOC_COUNTERS = (("accepted", "fixes.accepted"), ("rejected", "fixes.rejected"), ("too_old", "fixes.too_old"),
                 ("out_of_range", "fixes.out_of_range"), ("before_start", "fixes.before_start"),
                 ("reacquired", "reacquired"), ("reanchors", "reanchors"), ("probes", "probes"),
                 ("probe_failures", "probe_failures"), ("clamped", "clamped"), ("guard_holds", "guard_holds"),
                 ("failed", "failed"))
_STATUS_COUNTERS = ("rejected_fixes", "dropped_fixes")  # status.counters: refused at ingestion, queue overflow


def counters(status: dict[str, Any]) -> dict[str, int]:
    """Every localization counter of one status message (absent ones left out)."""
    loc = status.get("localization") or {}
    out: dict[str, int] = {}
    for name, path in _LOC_COUNTERS:
        node: Any = loc
        for part in path.split("."):
            node = node.get(part) if isinstance(node, dict) else None
        if isinstance(node, int):
            out[name] = node
    status_counters = status.get("counters") or {}
    for name in _STATUS_COUNTERS:
        value = status_counters.get(name) if isinstance(status_counters, dict) else None
        if isinstance(value, int):
            out[name] = value
    return out


def _activity(loc: dict[str, Any]) -> str:
    """What the localization is doing: acquiring, probing, re-acquiring, holding (lost), or its mode."""
    mode = str(loc.get("mode", "-"))
    if loc.get("acquiring"):
        return "acquiring"  # start-up: fixes came, not yet enough that agree
    if mode != "lost":
        return mode
    if loc.get("probing"):
        return "probing"
    reason = str(loc.get("lost_reason") or "")
    return "holding" if "holding" in reason else "reacquiring"


def localization_view(status: dict[str, Any], previous: dict[str, int] | None) -> dict[str, Any] | None:
    """The monitor's localization dict for one robot (None without status.localization); `previous`:
    its counters at the previous refresh (None: the first look, nothing rose)."""
    loc = status.get("localization")
    if not isinstance(loc, dict):
        return None
    now = counters(status)
    risen = {} if previous is None else {k: v - previous.get(k, 0) for k, v in now.items() if v > previous.get(k, 0)}
    return {"mode": loc.get("mode"), "activity": _activity(loc), "source": loc.get("source"),
            "probing": bool(loc.get("probing")), "lost_reason": loc.get("lost_reason"),
            "reacquired": loc.get("reacquired"), "reanchors": loc.get("reanchors"),
            "reanchor_m": loc.get("reanchor_m"), "last_fix_age_s": loc.get("last_fix_age_s"),
            "counters": now, "risen": risen}


def localization_line(view: dict[str, Any]) -> str:
    """`  local   <activity> (mode, pose source)  [why lost]  re-acquired N, re-anchored M (last +x m)  rose: ...`"""
    parts = [f"  local   {view['activity']} (mode {view.get('mode') or '-'}, pose {view.get('source') or '-'})"]
    if view.get("lost_reason"):
        parts.append(f"[{view['lost_reason']}]")
    shift = view.get("reanchor_m")
    anchored = f" (last {shift:+.3f} m)" if isinstance(shift, int | float) and view.get("reanchors") else ""
    parts.append(f"re-acquired {view.get('reacquired', '-')}, re-anchored {view.get('reanchors', '-')}{anchored}")
    risen = view.get("risen") or {}
    parts.append("rose: " + (", ".join(f"{k} +{v}" for k, v in risen.items()) if risen else "nothing"))
    return "  ".join(parts)
