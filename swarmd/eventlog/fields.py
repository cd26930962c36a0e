"""How each field type of a record is written to JSON and read back, strictly."""

from __future__ import annotations

import operator
from collections.abc import Callable
from dataclasses import dataclass, fields
from numbers import Real
from typing import Any, get_type_hints

from swarmd.core.messages import DroneId
from swarmd.eventlog.records import RECORD_TYPES, Counts, Entry, Ids, Record, Reports, Vector


class FieldError(Exception):
    """A field's value does not fit its type (the reader adds file, line and field)."""


def json_type(value: object) -> str:
    names = {bool: "a boolean", int: "an integer", float: "a number", str: "a string"}
    names |= {list: "a list", dict: "an object", type(None): "null"}
    return names.get(type(value), type(value).__name__)


def _wrong(expected: str, value: object) -> FieldError:
    return FieldError(f"expected {expected}, got {json_type(value)}")


def int_field(value: object) -> int:
    if type(value) is not int:
        raise _wrong("an integer", value)
    return value


def _count(value: object) -> int:
    if type(value) is not int or value < 0:
        raise _wrong("a count (an integer >= 0)", value)
    return value


def id_field(value: object) -> DroneId:
    if type(value) is not int or value < 0:
        raise _wrong("a drone id (an integer >= 0)", value)
    return DroneId(value)


def float_field(value: object) -> float:
    # An integer is a number too (a hand-written or another tool's log may drop ".0").
    if type(value) is not float and type(value) is not int:
        raise _wrong("a number", value)
    return float(value)


def str_field(value: object) -> str:
    if type(value) is not str:
        raise _wrong("a string", value)
    return value


def bool_field(value: object) -> bool:
    if type(value) is not bool:
        raise _wrong("true or false", value)
    return value


def _list(value: object, expected: str) -> list[object]:
    if type(value) is not list:
        raise _wrong(expected, value)
    return value


def _vector(value: object) -> Vector:
    return tuple(float_field(x) for x in _list(value, "a list of numbers"))


def _ids(value: object) -> Ids:
    return tuple(id_field(x) for x in _list(value, "a list of drone ids"))


def _report(value: object) -> tuple[DroneId, Vector]:
    pair = _list(value, "a report [id, position]")
    if len(pair) != 2:
        raise _wrong("a report [id, position]", value)
    return id_field(pair[0]), _vector(pair[1])


def _reports(value: object) -> Reports:
    return tuple(_report(x) for x in _list(value, "a list of reports"))


def _counts(value: object) -> Counts:
    if type(value) is not dict:
        raise _wrong("an object of counts", value)
    return {str(key): _count(count) for key, count in value.items()}


@dataclass(frozen=True)
class _Codec:
    """How one field type is written (`encode`: ours, so a misfit raises TypeError)
    and read back (`decode`: from a file, so a misfit raises `FieldError`)."""

    encode: Callable[[Any], Any]
    decode: Callable[[object], Any]


def _enc_float(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise TypeError(f"log field wants a number, got {value!r}")  # our bug
    return float(value)


def _enc_str(value: Any) -> str:
    if not isinstance(value, str):
        raise TypeError(f"log field wants a string, got {value!r}")  # our bug
    return value


def _enc_bool(value: Any) -> bool:
    if not isinstance(value, bool):
        raise TypeError(f"log field wants a bool, got {value!r}")  # our bug
    return value


def _enc_vector(value: Any) -> list[float]:
    return [_enc_float(x) for x in value]


def _enc_ids(value: Any) -> list[int]:
    return [operator.index(x) for x in value]


_CODECS: dict[object, _Codec] = {
    int: _Codec(operator.index, int_field),
    float: _Codec(_enc_float, float_field),
    str: _Codec(_enc_str, str_field),
    bool: _Codec(_enc_bool, bool_field),
    DroneId: _Codec(operator.index, id_field),
    Vector: _Codec(_enc_vector, _vector),
    Ids: _Codec(_enc_ids, _ids),
    Reports: _Codec(lambda v: [[operator.index(d), _enc_vector(p)] for d, p in v], _reports),
    Counts: _Codec(lambda v: {_enc_str(k): operator.index(n) for k, n in v.items()}, _counts),
}


def _schema(cls: type[Record]) -> tuple[tuple[str, _Codec], ...]:
    hints = get_type_hints(cls)
    return tuple((f.name, _CODECS[hints[f.name]]) for f in fields(cls))


# Every record type's fields in order, each with its codec (a KeyError here, at
# import, is a record field of a type the log cannot carry: our bug).
SCHEMAS: dict[type[Record], tuple[tuple[str, _Codec], ...]] = {
    cls: _schema(cls) for cls in RECORD_TYPES
}


def to_json(entry: Entry) -> dict[str, Any]:
    """The JSON object of `entry`'s line, in the order it is written. TypeError if a
    field does not hold its type (our bug)."""
    obj: dict[str, Any] = {
        "t_wall": _enc_float(entry.t_wall_s),
        "t_mission": _enc_float(entry.t_mission_s),
        "drone": operator.index(entry.drone),
        "event": entry.record.kind,
    }
    for name, codec in SCHEMAS[type(entry.record)]:
        obj[name] = codec.encode(getattr(entry.record, name))
    return obj
