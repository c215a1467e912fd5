"""Strict reading of the JSON mapping of a proto message, with field paths.

protobuf's own Python parser names the offending field inconsistently, so this
walks the JSON against the message descriptor first and raises InputError with
the path (snake_case proto names, [i] for repeated, oneof members included), the
same format as the C++ side. Then json_format builds the message.
"""
import base64
import math
from typing import Any

from google.protobuf import json_format
from google.protobuf.descriptor import Descriptor, FieldDescriptor as FD

from .errors import InputError, join

FLOAT_MAX = 3.4028234663852886e38
INT_RANGES = {
    FD.TYPE_UINT32: (0, 2**32 - 1), FD.TYPE_FIXED32: (0, 2**32 - 1),
    FD.TYPE_UINT64: (0, 2**64 - 1), FD.TYPE_FIXED64: (0, 2**64 - 1),
    FD.TYPE_INT32: (-(2**31), 2**31 - 1), FD.TYPE_SINT32: (-(2**31), 2**31 - 1), FD.TYPE_SFIXED32: (-(2**31), 2**31 - 1),
    FD.TYPE_INT64: (-(2**63), 2**63 - 1), FD.TYPE_SINT64: (-(2**63), 2**63 - 1), FD.TYPE_SFIXED64: (-(2**63), 2**63 - 1),
}
FLOAT_WORDS = {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}


def parse_message(obj: Any, message_class, path: str):
    """Check `obj` against the message type, then build the message."""
    check_message(obj, message_class.DESCRIPTOR, path)
    return json_format.ParseDict(obj, message_class())


def check_message(obj: Any, desc: Descriptor, path: str) -> None:
    if not isinstance(obj, dict):
        raise InputError(path, "must be a JSON object")
    oneofs: dict[str, str] = {}
    for key, value in obj.items():
        field = desc.fields_by_name.get(key) or _by_json_name(desc).get(key)
        if field is None:
            raise InputError(join(path, str(key)), "unknown field")
        fpath = join(path, field.name)
        if value is None:  # null is the JSON mapping's "absent"
            continue
        if field.containing_oneof is not None:
            other = oneofs.setdefault(field.containing_oneof.name, field.name)
            if other != field.name:  # named at the message, like the renderer's parser does
                raise InputError(path, f"oneof '{field.containing_oneof.name}' is set twice: '{other}' and '{field.name}'")
        if field.is_repeated:
            if not isinstance(value, list):
                raise InputError(fpath, "must be a JSON array")
            for i, item in enumerate(value):
                check_value(field, item, f"{fpath}[{i}]")
        else:
            check_value(field, value, fpath)


def check_value(field: FD, value: Any, path: str) -> None:
    t = field.type
    if t == FD.TYPE_MESSAGE:
        check_message(value, field.message_type, path)
    elif t in (FD.TYPE_FLOAT, FD.TYPE_DOUBLE):
        _check_float(value, path, FLOAT_MAX if t == FD.TYPE_FLOAT else math.inf)
    elif t in INT_RANGES:
        _check_int(value, path, *INT_RANGES[t])
    elif t == FD.TYPE_BOOL:
        if not isinstance(value, bool):
            raise InputError(path, "must be true or false")
    elif t == FD.TYPE_STRING:
        if not isinstance(value, str):
            raise InputError(path, "must be a string")
    elif t == FD.TYPE_BYTES:
        _check_bytes(value, path)
    elif t == FD.TYPE_ENUM:
        names = {v.name for v in field.enum_type.values}
        if not (isinstance(value, str) and value in names) and not (isinstance(value, int) and not isinstance(value, bool)):
            raise InputError(path, f"must be one of {sorted(names)}")


def _check_float(value: Any, path: str, limit: float) -> None:
    if isinstance(value, str):
        value = FLOAT_WORDS.get(value, value)
        try:
            value = float(value)
        except ValueError:
            raise InputError(path, f"invalid number {value!r}") from None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(path, "must be a number")
    if not math.isfinite(value):
        raise InputError(path, "must be finite")
    if abs(value) > limit:
        raise InputError(path, "out of range for a 32-bit float")


def _check_int(value: Any, path: str, lo: int, hi: int) -> None:
    if isinstance(value, str):
        try:
            value = int(value)
        except ValueError:
            raise InputError(path, f"invalid integer {value!r}") from None
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int):
        raise InputError(path, "must be an integer")
    if not lo <= value <= hi:
        raise InputError(path, f"must be >= {lo}" if value < lo else f"must be <= {hi}")


def _check_bytes(value: Any, path: str) -> None:
    try:
        base64.b64decode(value, validate=True)
    except Exception:
        raise InputError(path, "must be base64") from None


def _by_json_name(desc: Descriptor) -> dict:
    return {f.json_name: f for f in desc.fields}
