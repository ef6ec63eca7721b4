"""Build frozen dataclasses from parsed YAML, with one clear error per mistake.

``build(cls, data, path)`` checks unknown keys, types (bool is not a number, an int is a
float, lists become tuples, nested dataclasses recurse) and lets the dataclass's own
``__post_init__`` check ranges; every failure is a ConfigError "FILE: key.path: message".
"""

from __future__ import annotations

import dataclasses
import difflib
import typing
from collections.abc import Mapping
from typing import Any, Literal, get_args, get_origin

from companion.config.fields import is_optional, strip_optional, type_text
from companion.errors import ConfigError


def _error(file: str, key: str, message: str) -> ConfigError:
    return ConfigError(f"{file}: {key}: {message}" if key else f"{file}: {message}")


def _coerce(value: Any, hint: Any, file: str, key: str) -> Any:
    if value is None:
        if is_optional(hint):
            return None
        raise _error(file, key, f"must be {type_text(hint)}, got null")
    inner = strip_optional(hint)
    if dataclasses.is_dataclass(inner) and isinstance(inner, type):
        return build(inner, value, file, key)
    origin = get_origin(inner)
    if origin is Literal:
        if value not in get_args(inner):
            raise _error(file, key, f"must be {type_text(inner)}, got {value!r}")
        return value
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise _error(file, key, f"must be {type_text(inner)}, got {value!r}")
        args = get_args(inner)
        item_hints = [args[0]] * len(value) if args[-1] is Ellipsis else list(args)
        if len(item_hints) != len(value):
            raise _error(file, key, f"must be {type_text(inner)}, got {len(value)} items")
        return tuple(
            _coerce(v, h, file, f"{key}[{i}]")
            for i, (v, h) in enumerate(zip(value, item_hints, strict=True))
        )
    if inner is bool:
        if not isinstance(value, bool):
            raise _error(file, key, f"must be true or false, got {value!r}")
        return value
    if inner in (int, float):
        number = isinstance(value, int | float) and not isinstance(value, bool)
        if not number or (inner is int and not float(value).is_integer()):
            raise _error(file, key, f"must be {inner.__name__}, got {value!r}")
        return inner(value)
    if inner is str:
        if not isinstance(value, str):
            raise _error(file, key, f"must be a string, got {value!r}")
        return value
    return value


def build(cls: type, data: Any, file: str, path: str = "") -> Any:
    """cls(**data) with every key and value checked; ConfigError names file and key."""
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise _error(file, path or "(top level)", f"must be a mapping of keys, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        key = f"{path}.{name}" if path else str(name)
        if name not in fields:
            close = difflib.get_close_matches(str(name), list(fields), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise _error(file, key, f"unknown key{hint}; allowed: {', '.join(fields)}")
        kwargs[name] = _coerce(value, hints[name], file, key)
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as exc:
        message = str(exc)
        first = message.split(" ", 1)[0].rstrip(":")
        if first in fields:
            key = f"{path}.{first}" if path else first
            rest = message.split(" ", 1)[1] if " " in message else message
            raise _error(file, key, rest if rest.startswith("must") else message) from None
        raise _error(file, path, message) from None
