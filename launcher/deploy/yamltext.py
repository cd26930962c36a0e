"""Plain data (dicts, lists, strings, numbers, booleans) as block-style YAML text.

Every string value is written double-quoted with JSON's escapes, which YAML reads the
same way, so no value is ever re-typed by a YAML reader ("no" stays a string, "1.0"
is not a number); keys are plain where no reader could misread them. Lists of
scalars are written in flow style on one line. This is enough for compose files,
and needs no YAML library.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence

INDENT = "  "
PLAIN_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_.-]*")
# Words YAML 1.1 readers (PyYAML, so docker-compose v1) take for booleans or null.
RESERVED = frozenset({"y", "n", "yes", "no", "on", "off", "true", "false", "null"})


def dumps(data: Mapping[str, object]) -> str:
    """`data` as a YAML document."""
    return "\n".join(_mapping(data, 0)) + "\n"


def _scalar(value: object) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return json.dumps(value, allow_nan=False)
    if isinstance(value, str):
        return json.dumps(value)
    raise TypeError(f"not a YAML scalar: {value!r}")  # our bug: only plain data comes here


def _key(key: str) -> str:
    plain = PLAIN_KEY.fullmatch(key) and key.lower() not in RESERVED
    return key if plain else json.dumps(key)


def _is_scalar(value: object) -> bool:
    return value is None or isinstance(value, bool | int | float | str)


def _mapping(data: Mapping[str, object], depth: int) -> list[str]:
    lines = []
    pad = INDENT * depth
    for key, value in data.items():
        label = f"{pad}{_key(str(key))}:"
        if _is_scalar(value):
            lines.append(f"{label} {_scalar(value)}")
        elif isinstance(value, Mapping):
            lines += [f"{label} {{}}"] if not value else [label, *_mapping(value, depth + 1)]
        elif isinstance(value, Sequence):
            lines += _sequence(label, value, depth)
        else:
            raise TypeError(f"not plain data at {key!r}: {value!r}")
    return lines


def _sequence(label: str, items: Sequence[object], depth: int) -> list[str]:
    if all(_is_scalar(item) for item in items):
        return [f"{label} [{', '.join(_scalar(item) for item in items)}]"]
    lines = [label]
    pad = INDENT * (depth + 1)
    for item in items:
        if _is_scalar(item):
            lines.append(f"{pad}- {_scalar(item)}")
        elif isinstance(item, Mapping) and item:
            nested = _mapping(item, depth + 2)
            lines.append(f"{pad}- {nested[0].lstrip()}")
            lines += nested[1:]
        else:
            raise TypeError(f"unsupported list item: {item!r}")
    return lines
