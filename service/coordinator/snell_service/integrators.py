"""What the service knows about each integrator, read from scene.proto's descriptors:
the fields of the `Integrator` oneof, their parameter messages and `(rule)` options."""
import json
from typing import Any

from google.protobuf.descriptor import FieldDescriptor as FD

from .proto import scene_pb2

JSON_TYPES = {FD.TYPE_FLOAT: "number", FD.TYPE_DOUBLE: "number", FD.TYPE_BOOL: "boolean",
              FD.TYPE_STRING: "string", FD.TYPE_UINT32: "integer", FD.TYPE_UINT64: "integer",
              FD.TYPE_INT32: "integer", FD.TYPE_INT64: "integer"}


def rule(field: FD) -> scene_pb2.Rule:
    return field.GetOptions().Extensions[scene_pb2.rule]


def default_of(field: FD) -> Any:
    """The rule's default as a Python value, or None."""
    text = rule(field).default_value
    return json.loads(text) if text else None


def describe(message_class) -> list[dict]:
    """Every field of a parameter message: name, type, default, bounds, doc (for /params)."""
    out = []
    for field in message_class.DESCRIPTOR.fields:
        r = rule(field)
        out.append({"name": field.name, "type": JSON_TYPES.get(field.type, "object"), "default": default_of(field),
                    "min": r.min if r.HasField("min") else None, "gt": r.gt if r.HasField("gt") else None,
                    "max": r.max if r.HasField("max") else None, "doc": r.doc})
    return out
