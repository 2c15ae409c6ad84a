"""The Zenoh key and payload reference (docs: reference/generated/zenoh.md) from wmr_drive.telemetry.schema.

The keys, their kinds and rates come from `KEY_SPACE`; each payload's fields, with their units (from
the field names) and descriptions (beside each field), from the payload structs. `undocumented()`
lists the payload fields without a description: a test fails on any.
"""

from __future__ import annotations

import msgspec
import msgspec.inspect as mi

from wmr_drive.telemetry.schema import KEY_SPACE
from wmr_drive.tools.docs_ref.markdown import code, table
from wmr_drive.tools.docs_ref.schema_walk import FieldRow, rows, walk
from wmr_drive.tools.docs_ref.units import unit_of

_INTRO = """\
# Zenoh keys and payloads

Every key the daemon declares under its prefix `P` (`telemetry.key_prefix`, default
`wmr/<robot.id>`), generated from `wmr_drive/telemetry/schema.py` when the documentation is built.
Payloads are JSON (`application/json`). Queryables answer `{"ok": true, ...}`, or an error reply
`{"ok": false, "error": "<reason>"}` that changes nothing. `t` is UNIX time of the control cycle in
seconds and `seq` the control cycle number, strictly increasing per key. The ROS 2 keys
(`telemetry.ros2`) are described with the ROS 2 bridge.
"""


def _structs() -> list[type[msgspec.Struct]]:
    seen: list[type[msgspec.Struct]] = []
    for key in KEY_SPACE:
        if isinstance(key.payload, type) and key.payload not in seen:
            seen.append(key.payload)
    return seen


def payload_rows(cls: type[msgspec.Struct]) -> list[tuple[str, mi.StructType, list[FieldRow]]]:
    return [(path, struct, [_with_time_unit(r) for r in rows(struct, path)]) for path, struct in walk(cls)]


def _with_time_unit(row: FieldRow) -> FieldRow:
    leaf = row.path.rsplit(".", 1)[-1]
    unit = "s" if leaf == "t" else unit_of(leaf)
    return FieldRow(row.path, row.type, row.default, unit, row.bounds, row.description, row.required)


def undocumented() -> list[str]:
    """`Payload.field` of every payload field without a description."""
    return [f"{cls.__name__}.{r.path}" for cls in _structs() for _, _, section in payload_rows(cls)
            for r in section if not r.description]


def _anchor(cls: type[msgspec.Struct]) -> str:
    return f"payload-{cls.__name__.lower()}"


def render() -> str:
    parts = [_INTRO, "\n## Keys\n\n"]
    parts.append(table(("key", "kind", "payload", "rate", "what"), (
        (code(f"P/{k.suffix}"), k.kind,
         f"[{k.payload.__name__}](#{_anchor(k.payload)})" if isinstance(k.payload, type) else k.payload,
         k.rate, k.description) for k in KEY_SPACE)))
    for cls in _structs():
        keys = ", ".join(code(f"P/{k.suffix}") for k in KEY_SPACE if k.payload is cls)
        parts.append(f"\n({_anchor(cls)})=\n## {cls.__name__}\n\n")
        doc = (cls.__doc__ or "").strip().split("\n\n")[0]
        if doc:
            parts.append(" ".join(doc.split()) + "\n\n")
        parts.append(f"On {keys}.\n\n")
        sections = payload_rows(cls)
        if not any(section for _, _, section in sections):
            parts.append("No fields: an empty payload or `{}`.\n")
        for path, _, section in sections:
            if not section:
                continue
            if path:
                parts.append(f"\n`{path.rstrip('.')}`:\n\n")
            parts.append(table(("field", "type", "unit", "bounds", "default", "description"),
                               ((code(r.path), r.type, r.unit, r.bounds,
                                 "(always)" if r.required else code(r.default), r.description) for r in section)))
    return "".join(parts)
