"""Markdown parameter table generated from the config dataclasses: docs/parameters.md.

Regenerate with ``python -m companion.config.table > docs/parameters.md`` (a test checks the
file is current). Range and meaning come from companion.config.fields metadata; for
dataclasses that do not use it (the planner's), the meaning falls back to the field's
trailing ``# comment`` or the class docstring's sentence naming it, and the range or the
choices are found by asking the dataclass's own validation about probe values.
"""

from __future__ import annotations

import dataclasses
import inspect
import re
import sys
import typing
from typing import Any

from companion.config.fields import range_text, type_text
from companion.config.mission import MissionConfig

_PROBE_BIG = 1e9
_INT_RANGE_RE = re.compile(r"integer from (-?\d+) to (-?\d+)")
_MAX_RE = re.compile(r"must be <= (-?[\d.]+)")
_MIN_RE = re.compile(r"must be >= (-?[\d.]+)")
_CHOICES_RE = re.compile(r"must be (one of [^;]+?)(?:;|, got|$)")


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def _comments(cls: type) -> dict[str, str]:
    """Trailing comments of the field lines in cls's source: {name: comment}."""
    try:
        source = inspect.getsource(cls)
    except (OSError, TypeError):
        return {}
    found = re.findall(r"^\s+(\w+): [^=\n]+=[^#\n]*#\s*(.+)$", source, flags=re.MULTILINE)
    return {name: comment.strip() for name, comment in found}


def _docstring_sentence(cls: type, name: str) -> str:
    """The class docstring's first sentence that names ``name`` inside double backquotes."""
    text = " ".join((inspect.getdoc(cls) or "").split())
    pattern = re.compile(rf"``[^`]*\b{re.escape(name)}\b[^`]*``")
    for sentence in re.split(r"(?<=\.)\s+", text):
        if pattern.search(sentence):
            return sentence.replace("``", "")
    return ""


def _accepts(cls: type, name: str, value: Any) -> tuple[bool, str]:
    try:
        cls(**{name: value})
    except (ValueError, TypeError) as exc:
        return False, str(exc)
    return True, ""


def _probe_range(cls: type, name: str, default: Any) -> str:
    """"[0, inf)", "(0, inf)", "[2, inf)", "one of a, b", ... from cls's own validation."""
    if isinstance(default, str):
        ok, message = _accepts(cls, name, "\x00not a choice")
        match = _CHOICES_RE.search(message)
        return "" if ok or match is None else match.group(1)
    if isinstance(default, bool) or not isinstance(default, int | float | tuple):
        return ""
    def as_field(v: float) -> Any:
        if isinstance(default, tuple):
            return tuple(type(d)(v) for d in default)
        return type(default)(v)

    if _accepts(cls, name, as_field(-_PROBE_BIG))[0]:
        left = "(-inf"
    elif isinstance(default, int):
        lows = [v for v in range(-1, 11) if _accepts(cls, name, as_field(v))[0]]
        if not lows:
            return ""
        left = f"[{lows[0]}"
    elif _accepts(cls, name, as_field(0.0))[0]:
        left = "[0"
    elif (probe := _accepts(cls, name, as_field(1e-9)))[0]:
        left = "(0"
    elif lower := _MIN_RE.search(probe[1]):
        left = f"[{lower.group(1)}"
    else:
        return ""
    ok, message = _accepts(cls, name, as_field(_PROBE_BIG))
    if ok:
        return f"{left}, inf)"
    bounds = _INT_RANGE_RE.search(message)
    if bounds:
        return f"[{bounds.group(1)}, {bounds.group(2)}]"
    upper = _MAX_RE.search(message)
    return f"{left}, {upper.group(1)}]" if upper else ""


def _rows(cls: type, prefix: str) -> list[tuple[str, str, str, str, str]]:
    rows = []
    hints = typing.get_type_hints(cls)
    comments = _comments(cls)
    for f in dataclasses.fields(cls):
        key = f"{prefix}.{f.name}"
        default = _default(f)
        if dataclasses.is_dataclass(default):
            rows.extend(_rows(type(default), key))
            continue
        shown = "null" if default is None else (
            str(default).lower() if isinstance(default, bool) else str(default))
        kind = type_text(hints[f.name])
        if f.metadata:
            limits, doc = range_text(f.metadata), f.metadata.get("doc", "")
        else:
            limits = _probe_range(cls, f.name, default)
            doc = comments.get(f.name) or _docstring_sentence(cls, f.name)
            if limits.startswith("one of"):
                kind, limits = limits, ""
        args = typing.get_args(hints[f.name])
        items = typing.get_origin(hints[f.name]) is tuple and args and \
            dataclasses.is_dataclass(args[0])
        rows.append((key, kind, f"`{shown}`", "1 or more items" if items else limits, doc))
        if items:
            rows.extend(_rows(args[0], f"{key}[]"))  # the fields of each list item
    return rows


def parameter_table() -> str:
    """One markdown table of every mission key with type, default, range and meaning."""
    hints = typing.get_type_hints(MissionConfig)
    lines = ["| key | type | default | range | meaning |", "|---|---|---|---|---|"]
    for f in dataclasses.fields(MissionConfig):
        if f.name == "source":
            continue
        cls = typing.get_args(hints[f.name])[0] if f.name == "goal" else hints[f.name]
        for row in _rows(cls, f.name):
            lines.append("| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |")
    return "\n".join(lines) + "\n"


def parameters_markdown() -> str:
    """docs/parameters.md: a heading, how it is made, and the table."""
    return (
        "# Mission parameters\n\n"
        "Every key of the mission YAML (`scp-companion check-config FILE` prints a file's\n"
        "resolved values). Generated from the parameter dataclasses by\n"
        "`python -m companion.config.table > docs/parameters.md`; do not edit by hand.\n\n"
        + parameter_table()
    )


if __name__ == "__main__":
    sys.stdout.write(parameters_markdown())
