"""Jobs: submit, list, read, cancel."""
from typing import Any

from fastapi import APIRouter, Request

from ...errors import InputError
from ...job_request import parse_job
from ...queue import control, store
from ...schemas import ErrorPublic, JobPublic, JobsPublic
from ...views import job_public
from ..deps import JobDep, RedisDep, SettingsDep
from ..uploads import read_submission

router = APIRouter(prefix="/jobs", tags=["jobs"])

ERRORS = {413: {"model": ErrorPublic}, 422: {"model": ErrorPublic}}
SUBMISSION = {"requestBody": {"required": True, "content": {
    "application/json": {"schema": {"$ref": "#/components/schemas/JobCreate"}},
    "multipart/form-data": {"schema": {"type": "object", "required": ["job"], "properties": {
        "job": {"type": "string", "description": "the JobCreate JSON"},
        "files": {"type": "array", "items": {"type": "string", "format": "binary"},
                  "description": "one part per mesh; its filename is the mesh's `file`"}}}}}}}


@router.post("", status_code=201, response_model=JobPublic, responses=ERRORS, openapi_extra=SUBMISSION)
async def create_job(*, request: Request, r: RedisDep, settings: SettingsDep) -> Any:
    """Submit a job: JSON, or multipart/form-data with a `job` part and one file per mesh."""
    body, uploads = await read_submission(request, settings.max_upload_bytes)
    spec = parse_job(body, uploads, settings)
    missing = await store.missing_blob(r, spec.blob_refs)
    if missing:
        raise InputError(missing[0], f"no blob {missing[1]} is stored; upload it first (POST /api/v1/blobs)")
    job = await store.create_job(r, settings, spec)
    return job_public(job, await store.load_renders(r, job))


@router.get("", response_model=JobsPublic)
async def list_jobs(*, r: RedisDep) -> Any:
    """The most recent jobs, newest first."""
    jobs = []
    for job_id in await store.recent_job_ids(r):
        job = await store.load_job(r, job_id)
        if job is not None:
            jobs.append(job_public(job, await store.load_renders(r, job)))
    return {"jobs": jobs}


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
