"""What the service knows about each integrator, read from scene.proto's descriptors:
one entry per field of the `Integrator` oneof, with its `(integrator)` facts and the
`(rule)` options of its parameter message. Nothing here restates an integrator:
a new field in the oneof is a new entry."""
import json
from dataclasses import dataclass
from typing import Any

from google.protobuf.descriptor import FieldDescriptor as FD

from ..proto import scene_pb2

JSON_TYPES = {FD.TYPE_FLOAT: "number", FD.TYPE_DOUBLE: "number", FD.TYPE_BOOL: "boolean",
              FD.TYPE_STRING: "string", FD.TYPE_UINT32: "integer", FD.TYPE_UINT64: "integer",
              FD.TYPE_INT32: "integer", FD.TYPE_INT64: "integer"}


@dataclass(frozen=True)
class IntegratorInfo:
    name: str                  # the oneof field's name: "pt", "pm"
    params: type               # its parameter message class
    summary: str
    unit: str                  # what a budget counts (spp or passes): also the budget's field name
    pass_major: bool           # each pass builds a shared map: one unit per pass, pass affinity
    min_units_for_target: int  # a target error is trusted only after this many units
    default_units: int         # snell-submit's budget for a render that sets none
    biased: bool               # its error estimate is of the variance only

    def max_units(self, settings) -> int:
        """The service's limit on a budget of this unit (Settings.max_<unit>)."""
        return getattr(settings, f"max_{self.unit}")


def _read() -> dict[str, IntegratorInfo]:
    out = {}
    for field in scene_pb2.Integrator.DESCRIPTOR.oneofs_by_name["kind"].fields:
        facts = field.GetOptions().Extensions[scene_pb2.integrator]
        out[field.name] = IntegratorInfo(field.name, field.message_type._concrete_class, facts.summary, facts.unit,
                                         facts.pass_major, facts.min_units_for_target, facts.default_units,
                                         facts.biased)
    return out


INTEGRATORS: dict[str, IntegratorInfo] = _read()
NAMES: tuple[str, ...] = tuple(INTEGRATORS)
UNITS: tuple[str, ...] = tuple(dict.fromkeys(i.unit for i in INTEGRATORS.values()))


def info(name: str) -> IntegratorInfo:
    return INTEGRATORS[name]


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


def public() -> list[dict]:
    """Every integrator as /api/v1/params shows it (the viewer builds its form from this)."""
    return [{"name": i.name, "summary": i.summary, "budget": i.unit, "pass_major": i.pass_major,
             "min_units_for_target": i.min_units_for_target, "params": describe(i.params)}
            for i in INTEGRATORS.values()]
