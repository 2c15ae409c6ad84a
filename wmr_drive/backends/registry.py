"""The drive types: one line each, tying a `drives.<wheel>.type` name to its backend class.

The schemas belong to the config (wmr_drive/config/drives/, listed in `DRIVE_SCHEMAS`; the config
builds the `drives` union from them and knows nothing of the backends); this module maps each
schema's tag to where its backend lives. A backend class, with its protocol libraries (python-can,
canopen, pyserial) and its simulator, is imported only when a config asks for that drive type.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import TYPE_CHECKING

from wmr_drive.backends.base import Backend
from wmr_drive.config.base import ConfigError, DriveSection
from wmr_drive.config.drives import DRIVE_SCHEMAS

if TYPE_CHECKING:
    from wmr_drive.config import Config


@dataclass(frozen=True, slots=True)
class DriveType:
    """A registered drive type: its `drives.<wheel>` schema, and where its backend class lives."""

    schema: type[DriveSection]  # a tagged struct; its tag is the `type:` value
    backend: str  # "package.module:ClassName", imported on first use

    @property
    def name(self) -> str:
        return str(self.schema.__struct_config__.tag)


# One line per drive type: the `type:` tag of a schema in DRIVE_SCHEMAS -> its backend class.
BACKENDS: dict[str, str] = {
    "odrive": "wmr_drive.backends.odrive:OdriveBackend",
    "cia402": "wmr_drive.backends.cia402:Cia402Backend",
    "roboclaw": "wmr_drive.backends.roboclaw:RoboclawBackend",
}


def _drive_types() -> tuple[DriveType, ...]:
    """DRIVE_SCHEMAS (in their order) with their backends; a schema without a backend, or a backend
    without a schema, is a programming error caught at import."""
    tags = [str(s.__struct_config__.tag) for s in DRIVE_SCHEMAS]
    if sorted(tags) != sorted(BACKENDS):
        raise RuntimeError(f"drive schemas {tags} and backends {sorted(BACKENDS)} differ (backends/registry.py)")
    return tuple(DriveType(s, BACKENDS[tag]) for s, tag in zip(DRIVE_SCHEMAS, tags, strict=True))


DRIVE_TYPES: tuple[DriveType, ...] = _drive_types()

REGISTRY: dict[str, DriveType] = {t.name: t for t in DRIVE_TYPES}


def drive_schemas() -> tuple[type[DriveSection], ...]:
    """Every registered `drives.<wheel>` schema, in registry order (the config's DRIVE_SCHEMAS)."""
    return tuple(t.schema for t in DRIVE_TYPES)


def backend_class(name: str) -> type[Backend]:
    """The backend class of drive type `name`, importing its module now.

    Raises KeyError for an unknown name, ImportError when its libraries are missing, TypeError
    when the registered object is not a Backend.
    """
    module_name, _, class_name = REGISTRY[name].backend.partition(":")
    cls: object = getattr(importlib.import_module(module_name), class_name)
    if not (isinstance(cls, type) and issubclass(cls, Backend)):
        raise TypeError(f"{REGISTRY[name].backend} is not a wmr_drive.backends.Backend")
    return cls


def drive_type(cfg: Config) -> str:
    """The drives' type; both wheels must use the same one."""
    right = type(cfg.drives.right).__struct_config__.tag
    left = type(cfg.drives.left).__struct_config__.tag
    if right != left:
        raise ConfigError(f"drives: right is {right!r} but left is {left!r}; both wheels must use one drive type")
    return str(right)


def backend_for(cfg: Config) -> Backend:
    """The backend of the config's drive type, built from `cfg`."""
    kind = drive_type(cfg)
    try:
        cls = backend_class(kind)
    except (KeyError, ImportError) as exc:
        raise ConfigError(f"drives.right.type: drive type {kind!r} is not available: {exc}") from None
    return cls(cfg)
