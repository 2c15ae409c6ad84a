"""The config reference (docs: reference/generated/config.md) from the msgspec schema of wmr_drive.config.

Every key of every section with its type, default, unit (from the key's name), bounds (what msgspec
checks) and its one-line description, which lives once beside the field in the schema
(`Annotated[T, msgspec.Meta(description=...)]`). `undocumented()` lists the keys without one: a
test fails on any, and `described_aliases()` the shared type aliases that carry a description
(which would document every key using them, however little it says about each).
"""

from __future__ import annotations

import importlib
import pkgutil
import re
import typing
from collections.abc import Mapping
from types import ModuleType
from typing import Annotated

import msgspec
import msgspec.inspect as mi

import wmr_drive.config
from wmr_drive.config import Config
from wmr_drive.tools.docs_ref.markdown import code, prose
from wmr_drive.tools.docs_ref.schema_walk import FieldRow, rows, walk

_INTRO = """\
# Config reference

Every key of a robot config file (YAML), generated from the schema in `wmr_drive/config/` (the
drive schemas in `wmr_drive/config/drives/`) when the documentation is built: the type,
the default, the unit (every quantity's name ends in its unit), the bounds that `check-config`
enforces and the key's description, which is written once, beside the field. Unknown keys are
errors. Validate a file with `wmr-drive check-config FILE`; `--set key.path=value` overrides one key.

`drives.<wheel>` stands for `drives.right` and `drives.left` (both of the same `type`), and
`sim.wiring.<wheel>` for `sim.wiring.right` and `sim.wiring.left`.
"""


def config_rows() -> list[tuple[str, mi.StructType, list[FieldRow]]]:
    """(section path, struct, its rows) for every section of the config, in document order."""
    out = []
    for path, struct in walk(Config):
        shown = re.sub(r"\[[^\]]*\]", "", path)  # the heading names the drive type: drives.<wheel>.node_id
        out.append((shown.rstrip("."), struct, list(rows(struct, shown))))
    return out


def undocumented() -> list[str]:
    """The key paths whose field has no description."""
    return [r.path for _, _, section in config_rows() for r in section if not r.description]


def _carries_description(t: object) -> bool:
    """`Annotated[..., msgspec.Meta(description=...)]`, also as a member of a union (`X | None`)."""
    if typing.get_origin(t) is Annotated:
        return any(isinstance(m, msgspec.Meta) and m.description for m in t.__metadata__)  # type: ignore[attr-defined]
    return any(_carries_description(a) for a in typing.get_args(t))


def aliases_with_description(namespace: Mapping[str, object]) -> list[str]:
    """The names in `namespace` bound to a type alias that carries a description."""
    return [name for name, value in namespace.items() if _carries_description(value)]


def _config_modules() -> list[ModuleType]:
    pkg = wmr_drive.config
    found = pkgutil.walk_packages(pkg.__path__, f"{pkg.__name__}.")
    return [pkg, *(importlib.import_module(m.name) for m in found)]


def described_aliases() -> list[str]:
    """Type aliases of the config package (`Seconds = Annotated[float, msgspec.Meta(...)]`) that carry a
    description: it would document every key using the alias, and a key added with it and no doc()
    of its own would pass `undocumented()`. Descriptions go beside the field; aliases carry bounds."""
    return [f"{m.__name__}.{name}" for m in _config_modules() for name in aliases_with_description(vars(m))]


def _title(path: str, struct: mi.StructType) -> str:
    if not path:
        return "Top level"
    tag = struct.cls.__struct_config__.tag
    if tag is not None:
        return f"`{path}` with `type: {tag}`"
    return f"`{path}`"


def _default(text: str) -> str:
    return text if text.startswith("(") else code(text)  # (required), (section): words, not values


def entry(r: FieldRow) -> str:
    """One key as a definition: the key with its type and unit, then default, bounds and description."""
    unit = f", {r.unit}" if r.unit else ""
    facts = "required" if r.required else f"default {_default(r.default)}"
    if r.bounds:
        facts += f"; {r.bounds}"
    text = r.description[:1].upper() + r.description[1:] if r.description else "(no description)"
    return f"{code(r.path)} ({prose(r.type)}{unit})\n: {facts}. {prose(text)}\n"


def render() -> str:
    parts = [_INTRO]
    for path, struct, section in config_rows():
        parts.append(f"\n## {_title(path, struct)}\n\n")
        doc = (struct.cls.__doc__ or "").strip().split("\n\n")[0]
        if doc and struct.cls.__module__.startswith("wmr_drive"):
            parts.append(" ".join(doc.split()) + "\n\n")
        parts.append("\n".join(entry(r) for r in section))
    return "".join(parts)
