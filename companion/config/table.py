"""Markdown parameter tables generated from the config dataclasses (for the README)."""

from __future__ import annotations

import dataclasses
import typing
from typing import Any

from companion.config.fields import range_text, type_text
from companion.config.mission import MissionConfig


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def _rows(cls: type, prefix: str) -> list[tuple[str, str, str, str, str]]:
    rows = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        key = f"{prefix}.{f.name}"
        default = _default(f)
        if dataclasses.is_dataclass(default):
            rows.extend(_rows(type(default), key))
            continue
        shown = "null" if default is None else (
            str(default).lower() if isinstance(default, bool) else str(default))
        rows.append((key, type_text(hints[f.name]), f"`{shown}`", range_text(f.metadata),
                     f.metadata.get("doc", "")))
    return rows


def parameter_table() -> str:
    """One markdown table of every mission key with type, default, range and meaning.
    Fields declared without companion.config.fields metadata show no range or meaning."""
    hints = typing.get_type_hints(MissionConfig)
    lines = ["| key | type | default | range | meaning |", "|---|---|---|---|---|"]
    for f in dataclasses.fields(MissionConfig):
        if f.name == "source":
            continue
        cls = typing.get_args(hints[f.name])[0] if f.name == "goal" else hints[f.name]
        for row in _rows(cls, f.name):
            lines.append("| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |")
    return "\n".join(lines) + "\n"
