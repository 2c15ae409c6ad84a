"""Fields of msgspec structs as documentation rows: type, default, bounds and the field's description.

Shared by the config reference (wmr_drive.config.Config) and the Zenoh payload reference
(wmr_drive.telemetry.schema). A field's description is the `msgspec.Meta(description=...)` of its
annotation (`Annotated[T, msgspec.Meta(description="...")]`), written once beside the field.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import msgspec
import msgspec.inspect as mi

from wmr_drive.tools.docs_ref.units import unit_of

_BOUNDS = (("gt", ">"), ("ge", "≥"), ("lt", "<"), ("le", "≤"), ("min_length", "length ≥"),
           ("max_length", "length ≤"), ("pattern", "matches"))


@dataclass(frozen=True)
class FieldRow:
    """One documented field: `path` is its dotted key (``robot.wheel_radius_m``)."""

    path: str
    type: str
    default: str
    unit: str
    bounds: str
    description: str
    required: bool


def _strip(t: mi.Type) -> mi.Type:
    return t.type if isinstance(t, mi.Metadata) else t


def description_of(t: mi.Type) -> str:
    """The field's own description: on the annotation, or on the non-None member of `X | None`."""
    if isinstance(t, mi.Metadata) and t.extra_json_schema and "description" in t.extra_json_schema:
        return str(t.extra_json_schema["description"])
    if isinstance(t, mi.UnionType):
        for member in t.types:
            if not isinstance(member, mi.NoneType):
                found = description_of(member)
                if found:
                    return found
    return ""


def type_name(t: mi.Type) -> str:
    """A short, readable type: ``float``, ``int | null``, ``"csv" | "pv"``, ``list[str]``."""
    t = _strip(t)
    simple = {mi.FloatType: "float", mi.IntType: "int", mi.StrType: "str", mi.BoolType: "bool",
              mi.NoneType: "null", mi.AnyType: "any"}
    for kind, name in simple.items():
        if isinstance(t, kind):
            return name
    if isinstance(t, mi.LiteralType):
        return " | ".join(f'"{v}"' if isinstance(v, str) else str(v) for v in t.values)
    if isinstance(t, mi.UnionType):
        return " | ".join(type_name(m) for m in t.types)
    if isinstance(t, mi.ListType | mi.SetType | mi.FrozenSetType | mi.VarTupleType):
        return f"list[{type_name(t.item_type)}]"
    if isinstance(t, mi.TupleType):
        return "[" + ", ".join(type_name(m) for m in t.item_types) + "]"
    if isinstance(t, mi.DictType):
        return f"mapping[{type_name(t.key_type)}, {type_name(t.value_type)}]"
    if isinstance(t, mi.StructType):
        return "section" if t.cls.__struct_config__.tag is None else f"type: {t.cls.__struct_config__.tag}"
    return type(t).__name__.removesuffix("Type").lower()


def bounds_of(t: mi.Type) -> str:
    """The constraints msgspec checks (``> 0.0, ≤ 100.0``), of the value or of each tuple/list item."""
    t = _strip(t)
    if isinstance(t, mi.UnionType):
        return "; ".join(b for m in t.types if (b := bounds_of(m)))
    if isinstance(t, mi.TupleType):
        inner = {bounds_of(m) for m in t.item_types} - {""}
        return f"each {inner.pop()}" if len(inner) == 1 else "; ".join(sorted(inner))
    parts = [f"{sign} {getattr(t, attr)}" for attr, sign in _BOUNDS if getattr(t, attr, None) is not None]
    return ", ".join(parts)


def default_text(field: mi.Field) -> str:
    if field.required:
        return "(required)"
    value: Any = field.default
    if value is msgspec.NODEFAULT and field.default_factory is not msgspec.NODEFAULT:
        value = field.default_factory()
    if isinstance(value, msgspec.Struct):
        return "(section)" if type(value).__struct_config__.tag is None else msgspec.json.encode(
            msgspec.to_builtins(value)).decode()
    return msgspec.json.encode(msgspec.to_builtins(value)).decode()


def sub_structs(t: mi.Type) -> list[mi.StructType]:
    """The struct(s) a field holds: a section, an optional section, or a tagged union of them."""
    t = _strip(t)
    if isinstance(t, mi.StructType):
        return [t]
    if isinstance(t, mi.UnionType):
        return [s for m in t.types for s in sub_structs(m)]
    if isinstance(t, mi.ListType):
        return sub_structs(t.item_type)
    return []


def rows(struct: mi.StructType, prefix: str) -> Iterator[FieldRow]:
    """One row per field of `struct` (the tag field first for a tagged struct), without recursing."""
    cfg = struct.cls.__struct_config__
    if cfg.tag is not None and cfg.tag_field is not None:
        yield FieldRow(f"{prefix}{cfg.tag_field}", f'"{cfg.tag}"', "(required)", "", "",
                       f"selects this schema: {cfg.tag_field}: {cfg.tag}", True)
    for f in struct.fields:
        yield FieldRow(f"{prefix}{f.encode_name}", type_name(f.type), default_text(f), unit_of(f.encode_name),
                       bounds_of(f.type), description_of(f.type), f.required)


def _pairs_alike(struct: mi.StructType) -> bool:
    """A section of two wheels alike (`drives`, `sim.wiring`): `right` and `left` of one type."""
    by_name = {f.encode_name: _strip(f.type) for f in struct.fields}
    return {"right", "left"} <= by_name.keys() and by_name["right"] == by_name["left"]


def walk(cls: type[msgspec.Struct], prefix: str = "") -> Iterator[tuple[str, mi.StructType]]:
    """(dotted path, struct) of `cls` and of every section below it, in the order of the fields.

    A tagged struct's path names its tag (``drives.<wheel>[odrive].``); the `right` and `left`
    of a section of two wheels alike are documented once, as ``<wheel>``.
    """
    root = mi.type_info(cls)
    assert isinstance(root, mi.StructType)
    yield from _walk(root, prefix)


def _walk(struct: mi.StructType, path: str) -> Iterator[tuple[str, mi.StructType]]:
    yield path, struct
    pair = _pairs_alike(struct)
    for f in struct.fields:
        if pair and f.encode_name == "left":
            continue
        name = "<wheel>" if pair and f.encode_name == "right" else f.encode_name
        for sub in sub_structs(f.type):
            tag = sub.cls.__struct_config__.tag
            yield from _walk(sub, f"{path}{name}{f'[{tag}]' if tag is not None else ''}.")
