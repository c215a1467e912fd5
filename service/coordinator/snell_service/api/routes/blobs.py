"""Mesh content stored by sha256, for scenes to refer to by `blob`. Each principal
sees the blobs it uploaded (an admin sees all): naming a hash is not enough to
read content, or to learn that someone else stored it."""
import hashlib
from typing import Annotated, Any

from fastapi import APIRouter, Path, Request, Response

from ...core.auth import Principal
from ...errors import InputError
from ...queue import keys, store
from ...schemas import BlobPublic, ErrorPublic
from ..deps import OffloadDep, PrincipalDep, RedisDep, SettingsDep
from ..uploads import blob_content, read_limited

router = APIRouter(prefix="/blobs", tags=["blobs"])
Sha256 = Annotated[str, Path(pattern=r"^[0-9a-f]{64}$")]


async def keep_blob(r, settings, principal: Principal, content: bytes, sha: str | None = None) -> str:
    """Store content (it expires unless a job takes it, queue/store.py) and record that
    the principal may use it; returns its sha256."""
    sha = await store.store_blob(r, content, settings, sha)
    await r.sadd(keys.blobs_of(principal.name), sha)
    return sha


def checked_blob(content_type: str, body: bytes) -> tuple[bytes, str]:
    """The uploaded content and its sha256 (proportional to the size: run off the loop)."""
    content = blob_content(content_type, body)
    if not content:
        raise InputError("file", "the uploaded content is empty")
    return content, hashlib.sha256(content).hexdigest()


UPLOAD = {"requestBody": {"required": True, "content": {
    "application/octet-stream": {"schema": {"type": "string", "format": "binary"}},
    "multipart/form-data": {"schema": {"type": "object", "properties": {
        "file": {"type": "string", "format": "binary", "description": "the content (the first file part)"}}}}}}}


@router.post("", status_code=201, response_model=BlobPublic, openapi_extra=UPLOAD,
             responses={413: {"model": ErrorPublic}, 422: {"model": ErrorPublic}})
async def upload_blob(*, request: Request, r: RedisDep, settings: SettingsDep, principal: PrincipalDep,
                      offload: OffloadDep) -> Any:
    """Store mesh content (raw body, or a multipart file part); answers its sha256."""
    body = await read_limited(request, settings.max_upload_bytes)
    content, sha = await offload.in_thread(checked_blob, request.headers.get("content-type", ""), body,
                                           size=len(body))
    await keep_blob(r, settings, principal, content, sha)
    return {"sha256": sha, "size": len(content)}


async def _blob_size(r, principal: Principal, sha256: str) -> int:
    async with r.pipeline(transaction=False) as pipe:
        pipe.strlen(keys.blob(sha256))
        pipe.sismember(keys.blobs_of(principal.name), sha256)
        size, mine = await pipe.execute()
    if not size or not (mine or principal.is_admin):
        raise InputError("sha256", f"no blob {sha256}", 404)
    return size


@router.get("/{sha256}", response_class=Response,
            responses={200: {"content": {"application/octet-stream": {}}}, 404: {"model": ErrorPublic}})
async def read_blob_content(*, r: RedisDep, principal: PrincipalDep, sha256: Sha256) -> Response:
    """Stored content by its sha256."""
    await _blob_size(r, principal, sha256)
    return Response(await r.get(keys.blob(sha256)), media_type="application/octet-stream")


@router.head("/{sha256}", response_class=Response, responses={404: {"model": ErrorPublic}})
async def blob_exists(*, r: RedisDep, principal: PrincipalDep, sha256: Sha256) -> Response:
    """Whether content with this sha256 is stored (so a client can skip the upload)."""
    size = await _blob_size(r, principal, sha256)
    return Response(headers={"Content-Length": str(size)}, media_type="application/octet-stream")
