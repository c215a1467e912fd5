"""Creating jobs and reading them back; scenes and mesh blobs by content hash."""
import hashlib
import secrets
import time

from redis.asyncio import Redis
from redis.exceptions import ResponseError

from ..core.config import Settings
from ..job_request import JobSpec
from . import events, keys
from .records import Job, Render
from .status import JobStatus
from .schedule import MIN_UNITS_FOR_TARGET, Progress, pass_cap, plan
from .tasks import apply_plan


async def ensure_group(r: Redis) -> None:
    """The consumer group every worker reads through; created once, on any coordinator."""
    try:
        await r.xgroup_create(keys.TASKS, keys.GROUP, id="0", mkstream=True)
    except ResponseError as e:
        if "BUSYGROUP" not in str(e):
            raise


def new_job(spec: JobSpec, scene_id: str, owner: str) -> Job:
    return Job(secrets.token_hex(8), JobStatus.QUEUED, time.time(), spec.width, spec.height, spec.tile_size,
               spec.seed, scene_id, [r.name for r in spec.renders], owner=owner, name=spec.name)


def new_render(job: Job, index: int, spec, settings: Settings) -> Render:
    return Render(job.id, spec.name, index, spec.integrator, spec.config.SerializeToString(), spec.budget_kind,
                  spec.budget_value, pass_cap(spec.integrator, job.tile_size ** 2, settings.task_paths),
                  job.tiles, err_unknown=job.tiles, pixels=job.width * job.height)


async def create_job(r: Redis, settings: Settings, spec: JobSpec, owner: str = "") -> Job:
    """Store the scene, blobs and records, and queue each render's first passes, in one MULTI."""
    scene_bytes = spec.scene.SerializeToString(deterministic=True)
    job = new_job(spec, hashlib.sha256(scene_bytes).hexdigest(), owner)
    renders = [new_render(job, i, s, settings) for i, s in enumerate(spec.renders)]
    async with r.pipeline(transaction=True) as pipe:
        pipe.set(keys.scene(job.scene_id), scene_bytes)
        for sha, content in spec.blobs.items():
            pipe.set(keys.blob(sha), content)
        pipe.hset(keys.job(job.id), mapping=job.to_redis())
        pipe.zadd(keys.JOBS, {job.id: job.created_at})
        pipe.zadd(keys.jobs_of(owner), {job.id: job.created_at})
        pipe.sadd(keys.active_jobs_of(owner), job.id)
        if settings.job_retention_s:  # their keys have expired: forget them in the listings too
            pipe.zremrangebyscore(keys.JOBS, 0, job.created_at - settings.job_retention_s)
            pipe.zremrangebyscore(keys.jobs_of(owner), 0, job.created_at - settings.job_retention_s)
        pipe.hincrby(keys.JOB_STATUS_COUNTS, "queued", 1)
        for render in renders:
            pipe.hset(keys.render(job.id, render.name), mapping=render.to_redis())
            first = plan(render.budget_kind, render.budget_value, render.schedule, Progress(0, 0, 0.0, None),
                         settings.pass_window, max_units(render, settings),
                         MIN_UNITS_FOR_TARGET[render.integrator])
            apply_plan(pipe, job, render, first)
        events.add(pipe, job.id, "status")
        await pipe.execute()
    return job


def max_units(render: Render, settings: Settings) -> int:
    return settings.max_spp if render.integrator == "pt" else settings.max_passes


async def load_job(r: Redis, job_id: str) -> Job | None:
    fields = await r.hgetall(keys.job(job_id))
    return Job.from_redis(fields) if fields else None


async def load_renders(r: Redis, job: Job) -> list[Render]:
    async with r.pipeline(transaction=False) as pipe:
        for name in job.renders:
            pipe.hgetall(keys.render(job.id, name))
        return [Render.from_redis(f) for f in await pipe.execute()]


async def recent_job_ids(r: Redis, limit: int = 200, owner: str | None = None) -> list[str]:
    """Newest first: every job, or one principal's (owner)."""
    key = keys.JOBS if owner is None else keys.jobs_of(owner)
    return [i.decode() for i in await r.zrevrange(key, 0, limit - 1)]


async def missing_blob(r: Redis, refs: list[tuple[str, str]]) -> tuple[str, str] | None:
    """The first (field path, sha256) whose blob is not stored, if any."""
    for path, sha in refs:
        if not await r.exists(keys.blob(sha)):
            return path, sha
    return None


async def store_blob(r: Redis, content: bytes) -> str:
    sha = hashlib.sha256(content).hexdigest()
    await r.set(keys.blob(sha), content)
    return sha
