"""The `(rule)` options of scene.proto, read in Python: defaults, ranges, docs.

The C++ renderer reads the same options (renderer/src/schema/rules.cpp), and
tests/data/bad_scenes/cases.json holds the cases both must reject with the same
field path. Rules: default_value (JSON text) fills an absent field; required;
len (exact element count, when any are given); len_multiple; min / gt / max on
every number (each element of a repeated field); every float must be finite.
Defaults are filled only inside messages that are present: an absent message
such as `emission` means "none", not "one with defaults". Checks run in field
order, depth first, with the renderer's messages, so the first error found is
the same one. Cross-field constraints (mesh indices in range, a shape's
geometry, camera look_at != position...) are the renderer's alone: a scene that
breaks one fails its job in the worker with the renderer's field path.
"""
import json
import math
from typing import Any

from google.protobuf.descriptor import FieldDescriptor as FD
from google.protobuf.message import Message

from .errors import InputError, join
from .proto import scene_pb2

FLOATS = (FD.TYPE_FLOAT, FD.TYPE_DOUBLE)
JSON_TYPES = {FD.TYPE_FLOAT: "number", FD.TYPE_DOUBLE: "number", FD.TYPE_BOOL: "boolean",
              FD.TYPE_STRING: "string", FD.TYPE_UINT32: "integer", FD.TYPE_UINT64: "integer",
              FD.TYPE_INT32: "integer", FD.TYPE_INT64: "integer"}


def rule(field: FD) -> scene_pb2.Rule:
    return field.GetOptions().Extensions[scene_pb2.rule]


def apply_defaults_and_validate(msg: Message, path: str = "") -> None:
    """Fill defaults and check every rule of msg and the messages it holds."""
    for field in msg.DESCRIPTOR.fields:
        fpath = join(path, field.name)
        if field.is_repeated:
            _repeated(msg, field, rule(field), fpath)
        elif field.type == FD.TYPE_MESSAGE:
            _message(msg, field, rule(field), fpath)
        elif field.has_presence:
            _optional_scalar(msg, field, rule(field), fpath)


def default_of(field: FD) -> Any:
    """The rule's default as a Python value, or None."""
    text = rule(field).default_value
    return json.loads(text) if text else None


def value_or_default(msg: Message | None, name: str, message_class) -> Any:
    """A field's value, or its rule default when the field (or its message) is absent."""
    field = message_class.DESCRIPTOR.fields_by_name[name]
    if msg is not None and msg.HasField(name):
        return getattr(msg, name)
    return default_of(field)


def _repeated(msg: Message, field: FD, r, path: str) -> None:
    values = getattr(msg, field.name)
    if len(values) == 0 and r.default_value:
        values.extend(json.loads(r.default_value))
    if r.required and len(values) == 0:
        raise InputError(path, "required")
    if r.len and len(values) not in (0, r.len):
        raise InputError(path, f"must have {r.len} values, has {len(values)}")
    if r.len_multiple and len(values) % r.len_multiple:
        raise InputError(path, f"must have a multiple of {r.len_multiple} values, has {len(values)}")
    for i, value in enumerate(values):
        if field.type == FD.TYPE_MESSAGE:
            apply_defaults_and_validate(value, f"{path}[{i}]")
        else:
            _check_number(field, r, value, f"{path}[{i}]")


def _message(msg: Message, field: FD, r, path: str) -> None:
    if msg.HasField(field.name):
        apply_defaults_and_validate(getattr(msg, field.name), path)
    elif r.required:
        raise InputError(path, "required")


def _optional_scalar(msg: Message, field: FD, r, path: str) -> None:
    if not msg.HasField(field.name):
        if r.default_value:
            setattr(msg, field.name, json.loads(r.default_value))
        elif r.required:
            raise InputError(path, "required")
        else:
            return
    _check_number(field, r, getattr(msg, field.name), path)


def _check_number(field: FD, r, value: Any, path: str) -> None:
    if field.type not in FLOATS and field.type not in (FD.TYPE_UINT32, FD.TYPE_UINT64, FD.TYPE_INT32, FD.TYPE_INT64):
        return
    if field.type in FLOATS and not math.isfinite(value):
        raise InputError(path, "must be finite")
    if r.HasField("gt") and not value > r.gt:
        raise InputError(path, f"must be > {r.gt:g}")
    if r.HasField("min") and not value >= r.min:
        raise InputError(path, f"must be >= {r.min:g}")
    if r.HasField("max") and not value <= r.max:
        raise InputError(path, f"must be <= {r.max:g}")


def describe(message_class) -> list[dict]:
    """Every field of a parameter message: name, type, default, bounds, doc (for /params)."""
    out = []
    for field in message_class.DESCRIPTOR.fields:
        r = rule(field)
        item = {"name": field.name, "type": JSON_TYPES.get(field.type, "object"), "default": default_of(field),
                "min": r.min if r.HasField("min") else None, "gt": r.gt if r.HasField("gt") else None,
                "max": r.max if r.HasField("max") else None, "doc": r.doc}
        out.append(item)
    return out
