"""The example scenes shipped in renderer/scenes."""
import json
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Path as PathParam

from ...errors import InputError
from ...schemas import ErrorPublic, ExampleScenesPublic
from ..deps import PrincipalDep, RedisDep, SettingsDep
from .blobs import keep_blob

router = APIRouter(prefix="/scenes/examples", tags=["scenes"])


@router.get("", response_model=ExampleScenesPublic)
async def list_examples(*, settings: SettingsDep) -> Any:
    """The example scenes by name."""
    names = sorted(p.stem for p in settings.scenes_dir.glob("*.json"))
    return {"scenes": [{"name": n, "url": f"/api/v1/scenes/examples/{n}"} for n in names]}


@router.get("/{name}", responses={404: {"model": ErrorPublic}})
async def read_example(*, r: RedisDep, settings: SettingsDep, principal: PrincipalDep,
                       name: Annotated[str, PathParam(pattern=r"^[A-Za-z0-9_-]+$")]) -> Any:
    """One example scene's JSON, ready to submit: the mesh files it names are put in
    the blob store and their `blob` is set (a submitted scene never reads files)."""
    path = settings.scenes_dir / f"{name}.json"
    if not path.is_file():
        raise InputError("name", f"no example scene {name!r}", 404)
    scene = json.loads(path.read_text())
    for shape in scene.get("shapes", []):
        mesh = shape.get("mesh") or {}
        if mesh.get("file") and not mesh.get("blob"):
            content = _example_file(settings.scenes_dir, mesh["file"]).read_bytes()
            mesh["blob"] = await keep_blob(r, settings, principal, content)
    return scene


def _example_file(scenes_dir: Path, name: str) -> Path:
    """A file an example names, which must lie inside the examples directory."""
    path = (scenes_dir / name).resolve()
    if not path.is_relative_to(scenes_dir.resolve()) or not path.is_file():
        raise InputError("name", f"example mesh {name!r} is missing", 404)
    return path
