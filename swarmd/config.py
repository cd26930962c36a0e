"""Strict loading of frozen dataclass trees from JSON or TOML mappings.

Every file format in geoswarm (manifest, clue, truth, run config) is a frozen
dataclass tree. `from_mapping` builds one from parsed JSON/TOML and rejects unknown
keys, missing keys and wrong types by their dotted path, so a typo in a file is an
error that names the key rather than a silently ignored setting.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, TypeVar, get_args, get_origin, get_type_hints

from swarmd.errors import ConfigError

T = TypeVar("T")


def from_mapping(cls: type[T], data: object, where: str = "") -> T:
    """Build dataclass `cls` from `data`, raising ConfigError that names the bad key."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where or 'document'}: expected an object, got {_kind(data)}")
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"{where or 'document'}: unknown key(s) {', '.join(unknown)}")
    values: dict[str, Any] = {}
    for name, field in fields.items():
        path = f"{where}.{name}" if where else name
        if name in data:
            values[name] = _convert(hints[name], data[name], path)
        elif field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{path}: missing")
    return cls(**values)


def to_mapping(obj: object) -> Any:
    """The JSON-ready form of a dataclass tree (tuples become lists)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_mapping(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple | list):
        return [to_mapping(item) for item in obj]
    return obj


def load_file(cls: type[T], path: Path) -> T:
    """Load `cls` from a .json or .toml file with clear errors."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(f"{path}: cannot read ({err.strerror})") from err
    except UnicodeDecodeError as err:  # found by fuzz/ (docs/fuzzing.md)
        raise ConfigError(f"{path}: not UTF-8 text (byte {err.start})") from None
    try:
        data = tomllib.loads(text) if path.suffix == ".toml" else json.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError, RecursionError) as err:
        raise ConfigError(f"{path}: not valid {path.suffix.lstrip('.') or 'json'}: {err}") from err
    try:
        return from_mapping(cls, data)
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from err


def write_json_atomic(path: Path, data: object, *, mode: int = 0o644) -> None:
    """Write `data` as JSON (no NaN or infinity) to `path` with `write_bytes_atomic`."""
    text = json.dumps(data, indent=1, allow_nan=False) + "\n"
    write_bytes_atomic(path, text.encode("utf-8"), mode=mode)


def write_bytes_atomic(path: Path, data: bytes, *, mode: int = 0o644) -> None:
    """Write `data` to a temporary file beside `path`, then rename it into place, so that
    a reader never sees a half-written file (creates the directory if need be)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as out:
            out.write(data)
            out.flush()
            os.fsync(out.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def comma_floats(flag: str, text: str, count: int) -> tuple[float, ...]:
    """A flag's '120,-40' as (120.0, -40.0): exactly `count` finite numbers, or a
    ConfigError naming the flag."""
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise ConfigError(f"{flag} must be {count} comma-separated numbers, got {text!r}") from None
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise ConfigError(f"{flag} must be {count} finite comma-separated numbers, got {text!r}")
    return values


def _convert(hint: Any, value: object, path: str) -> Any:
    origin = get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        options = get_args(hint)
        if value is None and type(None) in options:
            return None
        inner = [o for o in options if o is not type(None)]
        return _convert(inner[0], value, path)
    if origin is tuple:
        return _convert_tuple(hint, value, path)
    if origin is typing.Literal:
        if value not in get_args(hint):
            choices = ", ".join(repr(c) for c in get_args(hint))
            raise ConfigError(f"{path}: must be one of {choices}, got {value!r}")
        return value
    if dataclasses.is_dataclass(hint):
        return from_mapping(hint, value, path)  # type: ignore[arg-type]
    return _convert_scalar(hint, value, path)


def _convert_tuple(hint: Any, value: object, path: str) -> tuple[Any, ...]:
    if not isinstance(value, list | tuple):
        raise ConfigError(f"{path}: expected a list, got {_kind(value)}")
    args = get_args(hint)
    if len(args) == 2 and args[1] is Ellipsis:
        return tuple(_convert(args[0], v, f"{path}[{i}]") for i, v in enumerate(value))
    if len(args) != len(value):
        raise ConfigError(f"{path}: expected {len(args)} items, got {len(value)}")
    return tuple(
        _convert(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True))
    )


def _convert_scalar(hint: Any, value: object, path: str) -> Any:
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true or false, got {_kind(value)}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: expected an integer, got {_kind(value)}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{path}: expected a number, got {_kind(value)}")
        if not math.isfinite(value):
            raise ConfigError(f"{path}: must be finite")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {_kind(value)}")
        return value
    raise TypeError(f"unsupported field type {hint!r} at {path}")  # our bug, not the file's


def _kind(value: object) -> str:
    return "null" if value is None else type(value).__name__
