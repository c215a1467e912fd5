"""The renderer's own checks of untrusted input, through its Python module
(renderer/python/module.cpp): the strict JSON pass, the scene parser with its
rules and cross-field checks, the integrators' parameters, and mesh import.
So the coordinator refuses at submit what a worker would, with the same field
path and the same words as `snell render`. Each call releases the GIL.

The module's errors become the coordinator's InputError (field path relative to
the request body)."""
from functools import wraps

try:
    import snell_renderer
except ImportError as e:  # pragma: no cover - only without a build
    raise ImportError(f"{e}: the renderer's Python module is missing; run `make build`") from e

from .errors import InputError
from .proto import scene_pb2

must_be = snell_renderer.must_be


def _as_input_error(fn):
    @wraps(fn)
    def call(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except snell_renderer.InputError as e:
            raise InputError(e.field, e.message) from None
    return call


@_as_input_error
def check_json(data: bytes, document: str = "") -> None:
    """Depth, duplicate keys, NaN/Infinity, double overflow, UTF-8: paths from the
    root, and `document` for the text as a whole."""
    snell_renderer.check_json(data, document)


@_as_input_error
def parse_scene(text: str | bytes, path: str) -> scene_pb2.Scene:
    """Scene JSON to a checked Scene with every default filled."""
    return scene_pb2.Scene.FromString(snell_renderer.parse_scene(text, path))


@_as_input_error
def parse_params(integrator: str, text: str | bytes, path: str) -> scene_pb2.Integrator:
    """An integrator's parameters JSON to a checked Integrator with every default filled."""
    return scene_pb2.Integrator.FromString(snell_renderer.parse_params(integrator, text, path))


@_as_input_error
def inspect_mesh(content: bytes, name: str, field: str):
    """Import a mesh as a worker would (its own bytes only); a MeshInfo, or InputError naming `field`."""
    return snell_renderer.inspect_mesh(content, name, field)
