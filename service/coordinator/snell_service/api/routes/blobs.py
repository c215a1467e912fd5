"""Mesh content stored by sha256, for scenes to refer to by `blob`."""
from typing import Annotated, Any

from fastapi import APIRouter, Path, Request, Response

from ...errors import InputError
from ...queue import keys, store
from ...schemas import BlobPublic, ErrorPublic
from ..deps import RedisDep, SettingsDep
from ..uploads import read_blob

router = APIRouter(prefix="/blobs", tags=["blobs"])
Sha256 = Annotated[str, Path(pattern=r"^[0-9a-f]{64}$")]


@router.post("", status_code=201, response_model=BlobPublic, responses={413: {"model": ErrorPublic}})
async def upload_blob(*, request: Request, r: RedisDep, settings: SettingsDep) -> Any:
    """Store mesh content (raw body, or a multipart file part); answers its sha256."""
    content = await read_blob(request, settings.max_upload_bytes)
    return {"sha256": await store.store_blob(r, content, settings), "size": len(content)}


async def _blob_size(r, sha256: str) -> int:
    size = await r.strlen(keys.blob(sha256))
    if not size:
        raise InputError("sha256", f"no blob {sha256}", 404)
    return size


@router.get("/{sha256}", response_class=Response,
            responses={200: {"content": {"application/octet-stream": {}}}, 404: {"model": ErrorPublic}})
async def read_blob_content(*, r: RedisDep, sha256: Sha256) -> Response:
    """Stored content by its sha256."""
    await _blob_size(r, sha256)
    return Response(await r.get(keys.blob(sha256)), media_type="application/octet-stream")


@router.head("/{sha256}", response_class=Response, responses={404: {"model": ErrorPublic}})
async def blob_exists(*, r: RedisDep, sha256: Sha256) -> Response:
    """Whether content with this sha256 is stored (so a client can skip the upload)."""
    size = await _blob_size(r, sha256)
    return Response(headers={"Content-Length": str(size)}, media_type="application/octet-stream")
