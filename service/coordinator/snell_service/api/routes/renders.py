"""A render's merged image, its tiles and its convergence history."""
import json
import os
from typing import Any

from fastapi import APIRouter, Response
from fastapi.responses import FileResponse
from starlette.background import BackgroundTask

from ... import exr
from ...errors import InputError
from ...queue import images, keys
from ...schemas import ErrorPublic, HistoryPublic
from ..deps import JobDep, OffloadDep, RedisDep, render_name

router = APIRouter(prefix="/jobs/{job_id}/renders", tags=["renders"])

EXR = {200: {"content": {"image/x-exr": {}}, "description": "EXR: R, G, B, variance.R/G/B, samples"},
       404: {"model": ErrorPublic}}


def exr_headers(filename: str) -> dict:
    return {"Content-Disposition": f'inline; filename="{filename}"', "Cache-Control": "no-store"}


@router.get("/{name}.exr", response_class=Response, responses=EXR)
async def render_exr(*, offload: OffloadDep, job: JobDep, name: str) -> Response:
    """The render's current merged image, at any time during the render."""
    path = await offload.render_exr(job, render_name(job, name))
    return FileResponse(path, media_type="image/x-exr", background=BackgroundTask(os.unlink, path),
                        headers=exr_headers(f"{job.id}-{name}.exr"))


@router.get("/{name}/tiles/{index}.exr", response_class=Response, responses=EXR)
async def tile_exr(*, r: RedisDep, offload: OffloadDep, job: JobDep, name: str, index: int) -> Response:
    """One tile's current merged pixels (index = ty * tiles_x + tx); the data window places it."""
    if not 0 <= index < job.tiles:
        raise InputError("index", f"tile index must be in [0, {job.tiles})", 404)
    pixels = await images.tile_pixels(r, job, render_name(job, name), index)
    x, y, _w, _h = job.tile_rect(index)
    data = await offload.in_thread(exr.encode, pixels, x, y, job.width, job.height, size=pixels.nbytes)
    return Response(data, media_type="image/x-exr", headers=exr_headers(f"{job.id}-{name}-{index}.exr"))


@router.get("/{name}/history", response_model=HistoryPublic, responses={404: {"model": ErrorPublic}})
async def render_history(*, r: RedisDep, job: JobDep, name: str) -> Any:
    """One point per completed pass: elapsed time, error estimate, samples per pixel."""
    points = await r.lrange(keys.history(job.id, render_name(job, name)), 0, -1)
    return {"points": [json.loads(p) for p in points]}
