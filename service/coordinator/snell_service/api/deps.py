"""Dependencies of the route handlers (Annotated aliases)."""
from typing import Annotated

from fastapi import Depends, Path, Request
from redis.asyncio import Redis

from ..core.config import Settings
from ..errors import InputError
from ..queue.records import Job
from ..queue.store import load_job


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_redis(request: Request) -> Redis:
    return request.app.state.redis


SettingsDep = Annotated[Settings, Depends(get_settings)]
RedisDep = Annotated[Redis, Depends(get_redis)]


async def get_job(r: RedisDep, job_id: Annotated[str, Path(pattern=r"^[0-9a-f]{1,64}$")]) -> Job:
    job = await load_job(r, job_id)
    if job is None:
        raise InputError("job_id", f"job {job_id} not found", 404)
    return job


JobDep = Annotated[Job, Depends(get_job)]


def render_name(job: Job, name: str) -> str:
    if name not in job.renders:
        raise InputError("name", f"job {job.id} has no render {name!r}", 404)
    return name
