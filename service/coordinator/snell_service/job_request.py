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

import numpy as np
from google.protobuf import json_format
from pydantic import ValidationError

from .core.config import Settings
from .errors import InputError, join
from .presets import PRESETS
from .proto import scene_pb2
from .queue.schedule import FIXED, OPEN
from .queue.spec import JobSpec, RenderSpec
from .scene_json import FLOAT_WORDS, parse_message
from .scene_rules import apply_defaults_and_validate, value_or_default
from .schemas import JobCreate, RenderCreate

PARAMS = {"pt": scene_pb2.PathParams, "pm": scene_pb2.PhotonParams}
UNIT = {"pt": "spp", "pm": "passes"}
SHA256 = re.compile(r"^[0-9a-f]{64}$")


# A JSON string literal (escapes included), and every byte that is not a bracket.
JSON_STRING = re.compile(rb'"[^"\\]*(?:\\.[^"\\]*)*"', re.S)
NOT_BRACKETS = bytes(range(256)).translate(None, b"[]{}")
# A \u escape of a UTF-16 surrogate: only these can make a string that is not Unicode.
SURROGATE_ESCAPE = re.compile(rb"\\u[dD][89a-fA-F]")
SURROGATE = re.compile("[\ud800-\udfff]")


def nesting_depth(data: bytes) -> int:
    """How deep the arrays and objects of a JSON text nest, without parsing it
    (brackets inside strings do not count); linear in the size, in C and numpy."""
    brackets = np.frombuffer(JSON_STRING.sub(b"", data).translate(None, NOT_BRACKETS), np.uint8)
    if not len(brackets):
        return 0
    steps = ((brackets == ord("[")) | (brackets == ord("{"))).astype(np.int32) * 2 - 1
    return int(np.cumsum(steps).max())


def loads(text: str | bytes, path: str, max_depth: int = Settings.model_fields["max_json_depth"].default) -> Any:
    """JSON text to Python, refused before parsing when nested deeper than max_depth;
    NaN and Infinity are read so that validation names their field, and a string
    that is not Unicode (a lone surrogate) is a 422 naming where it is."""
    data = text.encode("utf-8", "surrogatepass") if isinstance(text, str) else text
    depth = nesting_depth(data)
    if depth > max_depth:
        raise InputError(path, f"JSON nested {depth} levels deep; at most {max_depth} are accepted")
    try:
        value = json.loads(data, parse_constant=FLOAT_WORDS.__getitem__)
    except (ValueError, UnicodeDecodeError, RecursionError) as e:
        raise InputError(path, f"malformed JSON: {e}") from None
    if SURROGATE_ESCAPE.search(data):
        check_unicode(value, path)
    return value


def check_unicode(value: Any, path: str) -> None:
    """Every string and key of a parsed document is valid Unicode (no lone surrogate)."""
    if isinstance(value, str):
        if SURROGATE.search(value):
            raise InputError(path, "invalid string: a lone UTF-16 surrogate is not a character")
    elif isinstance(value, dict):
        for key, item in value.items():
            check_unicode(key, path)
            check_unicode(item, join(path, key))
    elif isinstance(value, list):
        for i, item in enumerate(value):
            check_unicode(item, f"{path}[{i}]")


def parse_job(body: Any, uploads: dict[str, bytes], settings: Settings) -> JobSpec:
    """Check the whole request; `uploads` maps an uploaded file's name to its bytes."""
    job = _job_create(body)
    scene = _scene(job.scene, settings.max_json_depth)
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
    """A pydantic error as an InputError with the body-relative path."""
    return InputError(loc_path(err["loc"]), err["msg"])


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


def _scene(raw: dict | str, max_depth: int) -> scene_pb2.Scene:
    if isinstance(raw, str):
        raw = loads(raw, "scene", max_depth)
    scene = parse_message(raw, scene_pb2.Scene, "scene")
    apply_defaults_and_validate(scene, "scene")
    return scene


def _resolution(scene: scene_pb2.Scene, s: Settings) -> tuple[int, int]:
    camera = scene.camera if scene.HasField("camera") else None
    width = value_or_default(camera, "width", scene_pb2.Camera)
    height = value_or_default(camera, "height", scene_pb2.Camera)
    if width > s.max_width:
        raise InputError("scene.camera.width", f"must be <= {s.max_width} on this service")
    if height > s.max_height:
        raise InputError("scene.camera.height", f"must be <= {s.max_height} on this service")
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
        raise InputError(path, f"{what} one budget: {UNIT[r.integrator]}, time_budget_s or target_rel_error (or a preset)")
    kind, value = next(iter(budget.items()))
    _check_budget(f"{path}.{kind}", r.integrator, kind, value, s)
    params = {**preset["params"], **r.params}
    config = _integrator(r.integrator, params, f"{path}.params")
    return RenderSpec(r.name, r.integrator, config, kind, value)


def _check_budget(path: str, integrator: str, kind: str, value: float, s: Settings) -> None:
    if kind in FIXED and kind != UNIT[integrator]:
        raise InputError(path, f"{integrator} renders count {UNIT[integrator]}, not {kind}")
    limits = {"spp": s.max_spp, "passes": s.max_passes, "time_budget_s": s.max_time_budget_s, "target_rel_error": 1.0}
    if not math.isfinite(value) or value > limits[kind]:
        raise InputError(path, f"must be <= {limits[kind]:g}")


def _integrator(name: str, params: dict, path: str) -> scene_pb2.Integrator:
    msg = parse_message(params, PARAMS[name], path)
    apply_defaults_and_validate(msg, path)
    config = scene_pb2.Integrator()
    getattr(config, name).CopyFrom(msg)
    return config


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
        elif mesh.blob:
            if not SHA256.match(mesh.blob):
                raise InputError(f"{path}.blob", "must be the lowercase hex sha256 of an uploaded blob")
            spec.blob_refs.append((f"{path}.blob", mesh.blob))
        elif mesh.file:
            raise InputError(f"{path}.file", f"no file {mesh.file!r} was uploaded with the job; a scene sent over "
                                             "HTTP cannot read files on the server (upload it, or give its blob)")
    unused = sorted(set(uploads) - set(matched.values()))
    if unused:
        raise InputError("upload", f"uploaded file {unused[0]!r} is not the file of any mesh in the scene")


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
