"""Bounded dataclass fields: one place for a parameter's default, range and meaning.

``bounded(1.0, lo=0.0, doc="...")`` stores the range and a one-line doc in the field's
metadata; ``check_fields(self)`` (called from ``__post_init__``) enforces types, ``Literal``
choices and ranges and raises ValueError naming the field and the allowed range. The config
loader and the README parameter table read the same metadata, so nothing is typed twice.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from typing import Any, Literal, Union, get_args, get_origin

_MISSING = dataclasses.MISSING


def bounded(
    default: Any,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    doc: str = "",
) -> Any:
    """A dataclass field with a default, an optional range [lo, hi] ((lo, hi) when open)."""
    meta = {"lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open, "doc": doc}
    if isinstance(default, list | dict):
        raise TypeError("mutable defaults are not allowed; use a tuple")
    return dataclasses.field(default=default, metadata=meta)


def documented(default: Any, doc: str) -> Any:
    """A dataclass field with a default and a doc line but no numeric range."""
    return bounded(default, doc=doc)


def _number_text(value: float) -> str:
    """10000000 rather than 1e+07 for whole numbers; %g otherwise."""
    return str(int(value)) if float(value).is_integer() else f"{value:g}"


def range_text(meta: typing.Mapping[str, Any]) -> str:
    """"[0, 10]", "(0, inf)", ... or "" when the field has no range."""
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is None and hi is None:
        return ""
    left = "(" if meta.get("lo_open") or lo is None else "["
    right = ")" if meta.get("hi_open") or hi is None else "]"
    lo_txt = "-inf" if lo is None else _number_text(lo)
    hi_txt = "inf" if hi is None else _number_text(hi)
    return f"{left}{lo_txt}, {hi_txt}{right}"


def is_optional(hint: Any) -> bool:
    return get_origin(hint) in (Union, types.UnionType) and type(None) in get_args(hint)


def strip_optional(hint: Any) -> Any:
    if is_optional(hint):
        rest = [a for a in get_args(hint) if a is not type(None)]
        return rest[0] if len(rest) == 1 else Union[tuple(rest)]  # noqa: UP007
    return hint


def type_text(hint: Any) -> str:
    """A short human name of a type hint: "float", "int | None", "one of a, b"."""
    if is_optional(hint):
        return f"{type_text(strip_optional(hint))} | None"
    if get_origin(hint) is Literal:
        return "one of " + ", ".join(str(a) for a in get_args(hint))
    if get_origin(hint) is tuple:
        args = get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"list of {type_text(args[0])}"
        return f"list of {len(args)} {type_text(args[0])}"
    return getattr(hint, "__name__", str(hint))


def _check_value(name: str, value: Any, hint: Any, meta: typing.Mapping[str, Any]) -> None:
    if value is None:
        if is_optional(hint):
            return
        raise ValueError(f"{name} must be {type_text(hint)}, got None")
    hint = strip_optional(hint)
    if get_origin(hint) is Literal:
        if value not in get_args(hint):
            raise ValueError(f"{name} must be {type_text(hint)}, got {value!r}")
        return
    if hint is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{name} must be bool, got {value!r}")
        return
    if hint in (int, float):
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        if hint is int:
            ok = ok and float(value).is_integer()
        if not ok:
            raise ValueError(f"{name} must be {hint.__name__}, got {value!r}")
        _check_range(name, float(value), meta)
        return
    if hint is str and not isinstance(value, str):
        raise ValueError(f"{name} must be str, got {value!r}")
    if get_origin(hint) is tuple and isinstance(value, tuple):
        for item in value:
            if isinstance(item, int | float) and not isinstance(item, bool):
                _check_range(name, float(item), meta)


def _check_range(name: str, value: float, meta: typing.Mapping[str, Any]) -> None:
    lo, hi = meta.get("lo"), meta.get("hi")
    bad = not math.isfinite(value) and not (value == math.inf and hi is None)
    if lo is not None:
        bad = bad or value < lo or (meta.get("lo_open") and value == lo)
    if hi is not None:
        bad = bad or value > hi or (meta.get("hi_open") and value == hi)
    if bad:
        raise ValueError(f"{name} must be in {range_text(meta) or '(-inf, inf)'}, got {value:g}")


def check_fields(obj: Any) -> None:
    """Validate every field of a dataclass instance against its type hint and range."""
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        _check_value(f.name, getattr(obj, f.name), hints[f.name], f.metadata)
