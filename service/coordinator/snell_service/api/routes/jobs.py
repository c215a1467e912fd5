"""Jobs: submit, list, read, cancel."""
import time
from typing import Any

from fastapi import APIRouter, Request
from redis.asyncio import Redis

from ... import limits
from ...errors import InputError
from ...queue import control, keys, store
from ...schemas import ErrorPublic, JobPublic, JobsPublic
from ...views import job_public
from ..deps import JobDep, OffloadDep, PrincipalDep, RedisDep, SettingsDep
from ..uploads import read_limited

router = APIRouter(prefix="/jobs", tags=["jobs"])

ERRORS = {413: {"model": ErrorPublic}, 422: {"model": ErrorPublic}, 429: {"model": ErrorPublic}}
LIST_LIMIT = 200
SUBMISSION = {"requestBody": {"required": True, "content": {
    "application/json": {"schema": {"$ref": "#/components/schemas/JobCreate"}},
    "multipart/form-data": {"schema": {"type": "object", "required": ["job"], "properties": {
        "job": {"type": "string", "description": "the JobCreate JSON"},
        "files": {"type": "array", "items": {"type": "string", "format": "binary"},
                  "description": "one part per mesh; its filename is the mesh's `file`"}}}}}}}


@router.post("", status_code=201, response_model=JobPublic, responses=ERRORS, openapi_extra=SUBMISSION)
async def create_job(*, request: Request, r: RedisDep, settings: SettingsDep, principal: PrincipalDep,
                     offload: OffloadDep) -> Any:
    """Submit a job: JSON, or multipart/form-data with a `job` part and one file per mesh."""
    arrived = time.time()  # the job's created_at: a time budget counts from the submission, parsing included
    body = await read_limited(request, settings.max_upload_bytes)
    spec = await offload.submission(request.headers.get("content-type", ""), body)
    await check_blob_refs(r, principal, spec.blob_refs)
    admission = await limits.admit(r, settings, principal.name, limits.job_work(spec, settings))
    job = None
    try:
        job = await store.create_job(r, settings, spec, principal.name, arrived)
        # The uploaded meshes can be named by their hash from now on, and the ones
        # named by hash stay nameable while they are used.
        await store.grant_blobs(r, settings, principal.name, [*spec.blobs, *(sha for _, sha in spec.blob_refs)])
    finally:
        await limits.settle(r, admission, job.id if job else None)
    return job_public(job, await store.load_renders(r, job))


async def check_blob_refs(r: Redis, principal, refs: list[tuple[str, str]]) -> None:
    """Every blob a scene names is stored and was uploaded by the caller (an admin may name any)."""
    if not refs:
        return
    async with r.pipeline(transaction=False) as pipe:
        for _path, sha in refs:
            pipe.exists(keys.blob(sha))
            store.granted(pipe, principal.name, sha)
        found = await pipe.execute()
    for i, (path, sha) in enumerate(refs):
        if not found[2 * i] or not (found[2 * i + 1] is not None or principal.is_admin):
            raise InputError(path, f"no blob {sha} is stored; upload it first (POST /api/v1/blobs)")


@router.get("", response_model=JobsPublic)
async def list_jobs(*, r: RedisDep, principal: PrincipalDep) -> Any:
    """The most recent jobs, newest first: the caller's own, or every job for an admin."""
    owner = None if principal.is_admin else principal.name
    jobs = await store.load_jobs(r, await store.recent_job_ids(r, LIST_LIMIT, owner=owner))
    return {"jobs": [job_public(job, renders) for job, renders in jobs]}


@router.get("/{job_id}", response_model=JobPublic, responses={404: {"model": ErrorPublic}})
async def read_job(*, r: RedisDep, job: JobDep) -> Any:
    """A job's status and each render's progress."""
    return job_public(job, await store.load_renders(r, job))


@router.delete("/{job_id}", response_model=JobPublic, responses={404: {"model": ErrorPublic}})
async def cancel_job(*, r: RedisDep, settings: SettingsDep, job: JobDep) -> Any:
    """Cancel: queued tiles are dropped and workers stop at their next heartbeat."""
    await control.cancel_job(r, settings, job.id)
    job = await store.load_job(r, job.id)
    return job_public(job, await store.load_renders(r, job))
