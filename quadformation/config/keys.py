"""The key table: every scenario key with its default, unit and meaning, generated from
the sections' own declarations (plug-in laws' tables included).

``quadformation keys`` prints it; ``scenarios/README.md`` carries it
(``python -m quadformation.scenario --write-readme``).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from quadformation.config.registry import laws
from quadformation.config.strategies import formations
from quadformation.config.scenario import TOP_DEFAULTS, TOP_LEVEL, sections
from quadformation.resources import scenario_dir

README_MARKER = "<!-- generated: python -m quadformation.scenario --write-readme -->"


def _owner(table: str) -> str:
    """", read by law(s) ..." for a law's table, ", read by formation.mode = ..." for a
    formation strategy's."""
    for key, registered in (("control.law", laws()), ("formation.mode", formations())):
        names = [item.name for item in registered.values() if table in item.sections]
        if names:
            return f" (read by {key} = {' / '.join(names)})"
    return ""


@dataclasses.dataclass(frozen=True)
class KeyRow:
    """One scenario key as the key table shows it."""

    table: str    # the section's table ("sim", "leader.sine"), "" for the top-level keys
    key: str      # dotted key, e.g. "sim.duration"
    default: str  # as TOML writes it; "computed" for a default derived from other keys
    unit: str
    doc: str      # meaning, choices and source
    owner: str = ""  # ", read by control.law = ..." on a law's table


def key_rows() -> list[KeyRow]:
    """Every scenario key, top-level keys first, then each section's in declaration order."""
    out = [KeyRow("", key, repr(TOP_DEFAULTS[key]).replace("'", '"') if key in TOP_DEFAULTS
                  else "", "-", doc) for key, doc in TOP_LEVEL.items()]

    def rows(prefix: str, cls: type, owner: str = ""):
        inst = cls()
        for f in dataclasses.fields(cls):
            value = getattr(inst, f.name)
            if dataclasses.is_dataclass(value):
                rows(f"{prefix}.{f.name}", type(value))
                continue
            meta = f.metadata
            default = "computed" if isinstance(value, float) and math.isnan(value) else (
                "[]" if value == [] else repr(value).replace("'", '"'))
            if isinstance(value, bool):
                default = str(value).lower()
            doc = meta.get("doc", "")
            choices = meta.get("choices")
            if choices:
                doc += " (one of: " + ", ".join(choices) + ")"
            if meta.get("source"):
                doc += f"; source: {meta['source']}"
            out.append(KeyRow(prefix, f"{prefix}.{f.name}", default, meta.get("unit", ""), doc,
                              owner))

    for key, cls in sections().items():
        rows(key, cls, _owner(key))
    return out


def describe_schema(rows: list[KeyRow] | None = None) -> str:
    """Markdown reference of every key (or of ``rows``): the body of scenarios/README.md."""
    lines = ["| key | default | unit | meaning |", "| --- | --- | --- | --- |"]
    owned = set()
    for row in key_rows() if rows is None else rows:
        note = row.owner if row.owner and row.table not in owned else ""  # once per table
        owned.add(row.table)
        lines.append(f"| `{row.key}` | {row.default} | {row.unit} | {row.doc}{note} |")
    return "\n".join(lines)


def write_readme(path: Path | None = None) -> None:
    """Regenerate the key table of scenarios/README.md (everything after the marker)."""
    path = scenario_dir() / "README.md" if path is None else path
    text = path.read_text(encoding="utf-8")
    head = text.split(README_MARKER)[0]
    path.write_text(head + README_MARKER + "\n\n" + describe_schema() + "\n", encoding="utf-8")
