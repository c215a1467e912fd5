"""Turn a submitted job (JSON text and uploaded mesh files) into a checked JobSpec.

Every error is an InputError whose field path is relative to the request body:
`scene.shapes[0].material.dielectric.ior`, `renders[1].spp`, `upload`.
Nothing here touches Redis; the blobs a scene refers to are checked by the caller.
"""
import hashlib
import json
import math
import re
from typing import Any

from google.protobuf import json_format
from pydantic import ValidationError

from .checks import check_json, inspect_mesh, must_be, parse_params, parse_scene
from .core.config import Settings
from .core.integrators import UNITS, info
from .errors import InputError
from .presets import PRESETS
from .proto import scene_pb2
from .queue.schedule import FIXED, OPEN
from .queue.spec import JobSpec, RenderSpec
from .schemas import JobCreate, RenderCreate



def loads(data: bytes, document: str) -> Any:
    """JSON text to Python, after the renderer's strict structural pass (checks.py):
    nesting depth, duplicate keys, NaN and Infinity, overflowing numbers, invalid
    UTF-8 and lone surrogates are 422s naming their field; `document` names the
    text as a whole (malformed JSON)."""
    check_json(data, document)
    try:
        return json.loads(data)
    except (ValueError, RecursionError) as e:  # not expected after check_json
        raise InputError(document, f"malformed JSON: {e}") from None


def parse_job(body: Any, uploads: dict[str, bytes], settings: Settings) -> JobSpec:
    """Check the whole request; `uploads` maps an uploaded file's name to its bytes."""
    job = _job_create(body)
    scene = _scene(job.scene)
    width, height = _resolution(scene, settings)
    renders = _renders(job.renders, settings)
    spec = JobSpec(scene, width, height, job.tile_size, job.seed, renders, name=job.name)
    _attach_meshes(spec, uploads)
    return spec


def _job_create(body: Any) -> JobCreate:
    try:
        return JobCreate.model_validate(body)
    except ValidationError as e:
        raise validation_error(e.errors()[0]) from None


def validation_error(err: dict) -> InputError:
    """A pydantic error as an InputError with the body-relative path, in the words
    of the scene's rules ("must be >= 1", not "Input should be greater than 0")."""
    return InputError(loc_path(err["loc"]), pydantic_message(err))


TYPE_WORDS = {"int_type": "must be an integer", "int_parsing": "must be an integer",
              "int_from_float": "must be an integer", "float_type": "must be a number",
              "float_parsing": "must be a number", "finite_number": "must be finite",
              "bool_type": "must be true or false", "string_type": "must be a string",
              "dict_type": "must be a JSON object", "model_type": "must be a JSON object",
              "model_attributes_type": "must be a JSON object", "list_type": "must be a JSON array",
              "missing": "required", "extra_forbidden": "unknown field"}
BOUNDS = {"greater_than": (">", "gt"), "greater_than_equal": (">=", "ge"),
          "less_than": ("<", "lt"), "less_than_equal": ("<=", "le")}


def pydantic_message(err: dict) -> str:
    kind, ctx = err["type"], err.get("ctx") or {}
    if kind in BOUNDS:
        op, key = BOUNDS[kind]
        return must_be(op, ctx[key])
    if kind in TYPE_WORDS:
        return TYPE_WORDS[kind]
    if kind == "literal_error":
        return f"must be one of {ctx['expected']}"
    if kind == "string_too_long":
        return f"must be at most {ctx['max_length']} characters"
    if kind == "string_pattern_mismatch":
        return f"must match {ctx['pattern']}"
    if kind == "too_short":
        return f"must have at least {ctx['min_length']} values"
    return err["msg"]


def loc_path(loc) -> str:
    path = ""
    for part in loc:
        if isinstance(part, int):
            path += f"[{part}]"
        elif part in ("body", "query", "path") and not path:
            continue
        elif part not in ("dict[str,any]", "str", "function-after[...]"):
            path = f"{path}.{part}" if path else str(part)
    return path


def _scene(raw: dict | str) -> scene_pb2.Scene:
    """The renderer's parser and checks (as `snell render` runs them) on the scene's
    text: given as text, or as an object, which the body's strict pass (loads) has
    checked already and which is written back as text here."""
    text = raw if isinstance(raw, str) else json.dumps(raw)
    return parse_scene(text, "scene")


def _resolution(scene: scene_pb2.Scene, s: Settings) -> tuple[int, int]:
    width, height = scene.camera.width, scene.camera.height  # defaults filled by parse_scene
    if width > s.max_width:
        raise InputError("scene.camera.width", f"{must_be('<=', s.max_width)} on this service")
    if height > s.max_height:
        raise InputError("scene.camera.height", f"{must_be('<=', s.max_height)} on this service")
    if width * height > s.max_pixels:
        raise InputError("scene.camera.width", f"{width}x{height} is over this service's limit of {s.max_pixels} pixels")
    return width, height


def _renders(renders: list[RenderCreate], s: Settings) -> list[RenderSpec]:
    if len(renders) > s.max_renders:
        raise InputError("renders", f"at most {s.max_renders} renders per job")
    out, names = [], set()
    for i, r in enumerate(renders):
        if r.name in names:
            raise InputError(f"renders[{i}].name", f"duplicate render name {r.name!r}")
        names.add(r.name)
        out.append(_render(i, r, s))
    return out


def _render(i: int, r: RenderCreate, s: Settings) -> RenderSpec:
    path = f"renders[{i}]"
    preset = PRESETS[r.preset][r.integrator] if r.preset else {"budget": {}, "params": {}}
    given = {k: getattr(r, k) for k in FIXED + OPEN if getattr(r, k) is not None}
    budget = given or dict(preset["budget"])
    if len(budget) != 1:
        what = "needs" if not budget else "takes only"
        raise InputError(path, f"{what} one budget: {info(r.integrator).unit}, time_budget_s or target_rel_error (or a preset)")
    kind, value = next(iter(budget.items()))
    _check_budget(f"{path}.{kind}", r.integrator, kind, value, s)
    params = {**preset["params"], **r.params}
    config = _integrator(r.integrator, params, f"{path}.params")
    return RenderSpec(r.name, r.integrator, config, kind, value)


def _check_budget(path: str, integrator: str, kind: str, value: float, s: Settings) -> None:
    unit = info(integrator).unit
    if kind in UNITS and kind != unit:
        raise InputError(path, f"{integrator} renders count {unit}, not {kind}")
    limits = {unit: info(integrator).max_units(s), "time_budget_s": s.max_time_budget_s, "target_rel_error": 1.0}
    if not math.isfinite(value) or value > limits[kind]:
        raise InputError(path, must_be("<=", limits[kind]))


def _integrator(name: str, params: dict, path: str) -> scene_pb2.Integrator:
    return parse_params(name, json.dumps(params), path)


def params_public(config: scene_pb2.Integrator) -> dict:
    """The integrator's parameters, defaults filled, as the JSON the API shows."""
    msg = getattr(config, config.WhichOneof("kind"))
    return json_format.MessageToDict(msg, preserving_proto_field_name=True)


def _attach_meshes(spec: JobSpec, uploads: dict[str, bytes]) -> None:
    """Point every mesh at stored content: an upload of its `file`, or its `blob`.
    A scene over HTTP never reads a file on the server's disk."""
    matched = match_uploads(spec.scene, uploads)
    for i, shape in enumerate(spec.scene.shapes):
        if not shape.HasField("mesh"):
            continue
        mesh, path = shape.mesh, f"scene.shapes[{i}].mesh"
        if i in matched:
            content = uploads[matched[i]]
            if not content:
                raise InputError(f"{path}.file", f"the uploaded file {matched[i]!r} is empty")
            mesh.blob = hashlib.sha256(content).hexdigest()
            spec.blobs[mesh.blob] = content
            spec.meshes.append((f"{path}.file", mesh.file, mesh.blob))
        elif mesh.blob:  # a lowercase hex sha256: parse_scene checked it
            spec.blob_refs.append((f"{path}.blob", mesh.blob))
        elif mesh.file:
            raise InputError(f"{path}.file", f"no file {mesh.file!r} was uploaded with the job; a scene sent over "
                                             "HTTP cannot read files on the server (upload it, or give its blob)")
    unused = sorted(set(uploads) - set(matched.values()))
    if unused:
        raise InputError("upload", f"uploaded file {unused[0]!r} is not the file of any mesh in the scene")


def inspect_meshes(meshes: list[tuple[str, str, bytes]]) -> None:
    """Import every uploaded mesh (field path, the scene's file name, which gives the
    format, content) as a worker will, so that one a worker would refuse is a 422
    naming its field. Its time grows with the file: the caller runs it off the loop."""
    for field, name, content in meshes:
        inspect_mesh(content, name, field)


def path_parts(name: str) -> tuple[str, ...]:
    """A relative path's components, whichever separator the client used."""
    return tuple(p for p in re.split(r"[/\\]", name) if p not in ("", "."))


def common_tail(a: tuple[str, ...], b: tuple[str, ...]) -> int:
    n = 0
    while n < min(len(a), len(b)) and a[-1 - n] == b[-1 - n]:
        n += 1
    return n


def match_uploads(scene: scene_pb2.Scene, uploads: dict[str, bytes]) -> dict[int, str]:
    """Shape index -> the uploaded file that is its mesh's `file`.

    Browsers send bare file names (`glass_blob.obj` for `meshes/glass_blob.obj`),
    or paths relative to an uploaded folder (`glass/meshes/glass_blob.obj`). So a
    mesh takes the upload whose path shares the longest tail of components with
    its `file`, at least the file name, when exactly one does; and one upload
    serves one `file` (two different files may not both fall back on it)."""
    if not uploads:
        return {}
    names = {u: path_parts(u) for u in uploads}
    matched, file_of_upload = {}, {}
    for i, shape in enumerate(scene.shapes):
        if not shape.HasField("mesh") or not shape.mesh.file or shape.mesh.blob and shape.mesh.file not in uploads:
            continue
        path, want = f"scene.shapes[{i}].mesh.file", path_parts(shape.mesh.file)
        scores = {u: common_tail(want, parts) for u, parts in names.items()}
        best = max(scores.values())
        if best == 0:
            continue
        if shape.mesh.file in uploads:
            choice = shape.mesh.file
        else:
            tied = sorted(u for u, n in scores.items() if n == best)
            if len(tied) > 1:
                raise InputError(path, f"{shape.mesh.file!r} could be any of the uploaded files {tied}; "
                                       "upload them with their paths relative to the scene")
            choice = tied[0]
        other = file_of_upload.setdefault(choice, shape.mesh.file)
        if path_parts(other) != want:
            raise InputError(path, f"the uploaded file {choice!r} could be {other!r} or {shape.mesh.file!r}; "
                                   "upload them with their paths relative to the scene")
        matched[i] = choice
    return matched
