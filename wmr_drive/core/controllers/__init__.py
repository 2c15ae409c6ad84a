"""The tracking controllers, chosen by name.

# spec: docs/controllers.md §6. Names: conventional (A), position_orientation (B), proposed (C),
# kanayama (K). Gains are keyed by the paper's symbols; missing ones take DEFAULT_GAINS.
All output wheel speed commands (right, left) [rad/s]; apply wmr_drive.core.limits afterwards and
call `notify_applied()` with what was sent.
"""

from __future__ import annotations

from collections.abc import Mapping

from wmr_drive.core.controllers.base import COMMAND_BOUND_RAD_S, Controller
from wmr_drive.core.controllers.conventional import ConventionalController
from wmr_drive.core.controllers.kanayama import KanayamaController
from wmr_drive.core.controllers.position_orientation import PositionOrientationController
from wmr_drive.core.controllers.proposed import COMPENSATORS, ProposedController
from wmr_drive.core.kinematics import DiffDriveGeometry

__all__ = [
    "COMMAND_BOUND_RAD_S",
    "COMPENSATORS",
    "CONTROLLER_NAMES",
    "DEFAULT_FEEDFORWARD",
    "DEFAULT_GAINS",
    "Controller",
    "ConventionalController",
    "KanayamaController",
    "PositionOrientationController",
    "ProposedController",
    "make_controller",
]

_CLASSES: dict[str, type[Controller]] = {
    cls.name: cls
    for cls in (
        ConventionalController,
        PositionOrientationController,
        ProposedController,
        KanayamaController,
    )
}
CONTROLLER_NAMES: tuple[str, ...] = tuple(_CLASSES)
DEFAULT_GAINS: dict[str, dict[str, float]] = {name: dict(cls.DEFAULT_GAINS) for name, cls in _CLASSES.items()}
DEFAULT_FEEDFORWARD: dict[str, bool] = {name: cls.DEFAULT_FEEDFORWARD for name, cls in _CLASSES.items()}


def make_controller(
    name: str,
    geometry: DiffDriveGeometry,
    gains: Mapping[str, float] | None = None,
    *,
    feedforward: bool | None = None,
    compensator: str = "reference",
) -> Controller:
    """A new controller `name` for `geometry`.

    `gains` by symbol; a symbol the controller does not use is an error (a typo must not be
    ignored silently). `feedforward` None: the controller's default (on for "proposed" only).
    `compensator` ("reference" | "literal") only affects "proposed".
    Raises ValueError naming the unknown controller, gain symbol or bad value.
    """
    if compensator not in COMPENSATORS:
        raise ValueError(f"compensator: expected one of {', '.join(COMPENSATORS)}, got {compensator!r}")
    cls = _CLASSES.get(name)
    if cls is None:
        raise ValueError(f"controller: unknown controller {name!r} (expected one of {', '.join(_CLASSES)})")
    if cls is ProposedController:
        return ProposedController(geometry, gains, feedforward=feedforward, compensator=compensator)
    return cls(geometry, gains, feedforward=feedforward)
