"""The state machine page (docs: reference/generated/state-machine.md and .svg) from wmr_drive.core.

Drawn from the `State` enum and `TRANSITIONS` (wmr_drive/core/state_transitions.py), which the tests
hold the state machine to: the states on a circle, one numbered arrow per (source, target) pair,
the numbers keyed to the table of causes below the picture. A plain SVG written here: no Graphviz
or JavaScript is needed to build or to view it.
"""

from __future__ import annotations

import math
from html import escape

from wmr_drive.core.state_machine_types import State
from wmr_drive.core.state_transitions import TRANSITIONS
from wmr_drive.tools.docs_ref.markdown import table

SVG_NAME = "state-machine.svg"
_W, _H, _RX, _RY, _BOX_W, _BOX_H = 760, 560, 290, 215, 110, 34
_STATE_DOC = {s: d for s, d in (
    (State.STARTING, "arming the drives"), (State.IDLE, "armed, standing still"),
    (State.TRACKING, "following a trajectory, then holding its final pose"), (State.TELEOP, "following cmd_vel"),
    (State.FAULT, "zero sent, drives IDLE, still reading and publishing; waits for cmd/reset"),
    (State.ESTOP, "as FAULT, entered on cmd/estop"), (State.STOPPING, "shutdown: zero and IDLE sent"))}


def edges() -> list[tuple[State, State, list[int]]]:
    """(source, target, the numbers of the TRANSITIONS rows drawn by this arrow), in table order."""
    out: dict[tuple[State, State], list[int]] = {}
    for number, t in enumerate(TRANSITIONS, start=1):
        for source in State:
            if source in t.sources and source != t.target:
                out.setdefault((source, t.target), []).append(number)
    return [(s, t, n) for (s, t), n in out.items()]


def _positions() -> dict[State, tuple[float, float]]:
    states = list(State)
    return {s: (_W / 2 + _RX * math.cos(2 * math.pi * i / len(states) - math.pi / 2),
                _H / 2 + _RY * math.sin(2 * math.pi * i / len(states) - math.pi / 2)) for i, s in enumerate(states)}


def _clip(x0: float, y0: float, x1: float, y1: float) -> tuple[float, float]:
    """Where the line from the centre (x0, y0) towards (x1, y1) leaves the state's box."""
    dx, dy = x1 - x0, y1 - y0
    scale = min((_BOX_W / 2 + 4) / abs(dx) if dx else math.inf, (_BOX_H / 2 + 4) / abs(dy) if dy else math.inf)
    return x0 + dx * scale, y0 + dy * scale


def svg() -> str:
    pos = _positions()
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {_W} {_H}" width="{_W}" height="{_H}" '
             'font-family="sans-serif" font-size="13">',
             '<defs><marker id="arrow" viewBox="0 0 10 10" refX="10" refY="5" markerWidth="7" markerHeight="7" '
             'orient="auto-start-reverse"><path d="M0,0 L10,5 L0,10 z" fill="#555"/></marker></defs>']
    for source, target, numbers in edges():
        (x0, y0), (x1, y1) = pos[source], pos[target]
        # Bend every arrow to its left: the two directions between a pair of states stay apart.
        mx, my = (x0 + x1) / 2, (y0 + y1) / 2
        length = math.hypot(x1 - x0, y1 - y0)
        cx, cy = mx - (y1 - y0) / length * 40, my + (x1 - x0) / length * 40
        sx, sy = _clip(x0, y0, cx, cy)
        ex, ey = _clip(x1, y1, cx, cy)
        parts.append(f'<path d="M{sx:.1f},{sy:.1f} Q{cx:.1f},{cy:.1f} {ex:.1f},{ey:.1f}" fill="none" '
                     'stroke="#555" stroke-width="1.3" marker-end="url(#arrow)"/>')
        lx, ly = (sx + 2 * cx + ex) / 4, (sy + 2 * cy + ey) / 4
        label = ",".join(str(n) for n in numbers)
        parts.append(f'<text x="{lx:.1f}" y="{ly + 4:.1f}" text-anchor="middle" fill="#1a5fb4" '
                     f'stroke="white" stroke-width="3" paint-order="stroke">{label}</text>')
    for state, (x, y) in pos.items():
        fill = "#fde2e1" if state in (State.FAULT, State.ESTOP) else "#e3f0e3" if state != State.STOPPING else "#eee"
        parts.append(f'<rect x="{x - _BOX_W / 2:.1f}" y="{y - _BOX_H / 2:.1f}" width="{_BOX_W}" height="{_BOX_H}" '
                     f'rx="8" fill="{fill}" stroke="#333"/>')
        parts.append(f'<text x="{x:.1f}" y="{y + 5:.1f}" text-anchor="middle" font-weight="bold">'
                     f'{escape(state.value)}</text>')
    parts.append("</svg>")
    return "\n".join(parts) + "\n"


def render() -> str:
    rows = [(str(n), ", ".join(s.value for s in State if s in t.sources), t.target.value, t.cause)
            for n, t in enumerate(TRANSITIONS, start=1)]
    return ("# State machine\n\nThe daemon's states (`State` in `wmr_drive/core/state_machine_types.py`) and every "
            "change between them (`TRANSITIONS` in `wmr_drive/core/state_transitions.py`), drawn when the "
            "documentation is built. The tests hold the state machine to this table: a state change that is "
            "not in it fails the test that makes it.\n\n"
            f"![The state machine: numbered arrows between the states]({SVG_NAME})\n\n"
            "## States\n\n" + table(("state", "meaning"), ((f"`{s.value}`", _STATE_DOC[s]) for s in State)) +
            "\n## Transitions\n\n" + table(("#", "from", "to", "cause"), rows))
