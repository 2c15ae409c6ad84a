"""Building blocks of the config schema, shared by its sections and the drive schemas (config/drives/).

It imports msgspec only, so every module of the config package (`wmr_drive.config`, which
assembles the `drives` union, and each drive type's `drives.<wheel>` schema) can import it without
an import cycle.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Literal, Self

import msgspec

WheelName = Literal["right", "left"]
GearRatio = Annotated[float, msgspec.Meta(gt=0.0, le=1000.0)]  # motor turns per wheel turn
Direction = Literal[1, -1]  # +1: positive motor turns drive the robot forward


def doc(description: str) -> msgspec.Meta:
    """A field's one-line description, written beside it: `key: Annotated[T, doc("...")] = default`.

    msgspec keeps it in the schema (msgspec.inspect, JSON schema); the config reference of the
    docs (reference/generated/config.md) is generated from it, and a test fails on a key without one.
    """
    return msgspec.Meta(description=description)


class ConfigError(Exception):
    """A config file or override is invalid; the message names file, key path and expectation."""


class Section(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """Base of every config section: unknown keys are errors, values are immutable."""


class DriveSection(Section, frozen=True):
    """Base of one drive type's `drives.<wheel>` schema.

    A subclass is a tagged struct (`tag="<type>", tag_field="type"`) in `wmr_drive/config/drives/`,
    listed in `wmr_drive.config.drives.DRIVE_SCHEMAS`; the config's `drives.right`/`drives.left` are
    the union of those. `wmr_drive.backends.registry` maps each tag to its backend class.
    """

    def check_pair(self, left: Self, bus: Mapping[str, object]) -> None:
        """Rules across both wheels (self is drives.right, of the same type as `left`) and the `bus` section.

        Raises ValueError("key.path: what is wrong"). Default: no rule.
        """
