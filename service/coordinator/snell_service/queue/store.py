"""Creating jobs and reading them back; scenes and mesh blobs by content hash.

Scenes and blobs are shared by every job that uses them (they are named by
their sha256): each counts the jobs that use it (keys.scene_refs, blob_refs),
is kept without expiry while any does, and gets the job retention as its
lifetime when the last of them ends, so it lives as long as the longest-lived
job that references it. An uploaded blob that no job takes expires after
`blob_unreferenced_ttl_s`.
"""
import hashlib
import json
import secrets
import time

from redis.asyncio import Redis

from ..core.config import Settings
from ..errors import InputError
from . import keys, lua, workers
from .records import Job, Render
from ..core.integrators import info
from .schedule import Progress, pass_cap, plan
from .spec import JobSpec
from .status import JobStatus


async def ensure_group(r: Redis) -> None:
    """Nothing to create up front: every pass stream is created with its consumer
    group when the pass is queued. Kept so that start-up checks Redis answers."""
    await r.ping()


def new_job(spec: JobSpec, scene_id: str, owner: str, created_at: float | None = None) -> Job:
    return Job(secrets.token_hex(8), JobStatus.QUEUED, time.time() if created_at is None else created_at,
               spec.width, spec.height, spec.tile_size, spec.seed, scene_id, [r.name for r in spec.renders],
               owner=owner, name=spec.name)


def new_render(job: Job, index: int, spec, settings: Settings) -> Render:
    return Render(job.id, spec.name, index, spec.integrator, spec.config.SerializeToString(), spec.budget_kind,
                  spec.budget_value, pass_cap(spec.integrator, job.tile_size ** 2, settings.task_paths),
                  job.tiles, err_unknown=job.tiles, pixels=job.width * job.height)


def builds_photon_maps(render: Render) -> bool:
    """Whether the render's passes each need a photon map (pass affinity applies)."""
    return info(render.integrator).pass_major


def window(render: Render, settings: Settings, live_workers: int) -> int:
    """Passes of a render in flight. A photon-mapping pass is best rendered by one
    worker, which builds its map once, so a worker done with its pass should find a
    fresh one rather than steal tiles (and build a map again). A worker leases its
    next pass as soon as it has rendered the last tiles of its pass, while those are
    still on their way to being committed, and the window moves only once they are.
    So when the last of N workers leases its next pass, the others may each hold two
    and it one: 2N passes in flight leave it a fresh one. With N + 1 (measured on 2
    workers, tests/bench pm), the two often finished their passes together, and the
    second stole half of the one spare: 1.125-1.375 maps per pass. What it costs: a
    tile's results of up to 2N - 1 passes may wait as deltas for an earlier pass."""
    if builds_photon_maps(render):
        return max(settings.pass_window, 2 * live_workers)
    return settings.pass_window


async def create_job(r: Redis, settings: Settings, spec: JobSpec, owner: str = "",
                     created_at: float | None = None) -> Job:
    """Store the scene, blobs and records, and queue each render's first passes, in one
    MULTI. Raises InputError for a blob that is not stored or a photon map that no
    registered worker can hold. created_at: when the submission arrived (now if None),
    where a time budget's clock starts (queue/progress.since_accepted)."""
    scene_bytes = spec.scene.SerializeToString(deterministic=True)
    job = new_job(spec, hashlib.sha256(scene_bytes).hexdigest(), owner, created_at)
    renders = [new_render(job, i, s, settings) for i, s in enumerate(spec.renders)]
    live = await workers.check_photon_maps_fit(r, settings, spec)  # InputError if no worker can hold a map
    refs = [sha for _path, sha in spec.blob_refs] + list(spec.blobs)
    blobs = sorted(set(refs))
    render_args = []
    for render in renders:
        first = plan(render.budget_kind, render.budget_value, render.schedule, Progress(0, 0, 0.0, None),
                     window(render, settings, live), max_units(render, settings),
                     info(render.integrator).min_units_for_target)
        render.enqueued = first.enqueue_until
        render_args += [render.name, json.dumps(render.to_redis()), render.config, first.enqueue_until,
                        "1" if builds_photon_maps(render) else "0"]
    cutoff = repr(job.created_at - settings.job_retention_s) if settings.job_retention_s else ""
    async with r.pipeline(transaction=True) as pipe:
        pipe.set(keys.scene(job.scene_id), scene_bytes, keepttl=True)
        for sha, content in spec.blobs.items():
            pipe.set(keys.blob(sha), content, keepttl=True)
        lua.create_job.queue(pipe, settings, job.id, json.dumps(job.to_redis()), owner, repr(job.created_at), cutoff,
                             len(blobs), *blobs, len(renders), *render_args)
        missing = (await pipe.execute())[-1]
    if missing:
        sha = blobs[missing - 1]
        path = next((p for p, s in spec.blob_refs if s == sha), "scene")
        raise InputError(path, f"no blob {sha} is stored; upload it first (POST /api/v1/blobs)")
    job.blobs = blobs
    return job


def max_units(render: Render, settings: Settings) -> int:
    return info(render.integrator).max_units(settings)


async def load_job(r: Redis, job_id: str) -> Job | None:
    fields = await r.hgetall(keys.job(job_id))
    return Job.from_redis(fields) if fields else None


async def load_renders(r: Redis, job: Job) -> list[Render]:
    async with r.pipeline(transaction=False) as pipe:
        for name in job.renders:
            pipe.hgetall(keys.render(job.id, name))
        return [Render.from_redis(f) for f in await pipe.execute()]


async def load_jobs(r: Redis, job_ids: list[str]) -> list[tuple[Job, list[Render]]]:
    """Jobs and their renders in two round trips whatever their number (for listings);
    ids of jobs that are gone are skipped."""
    async with r.pipeline(transaction=False) as pipe:
        for job_id in job_ids:
            pipe.hgetall(keys.job(job_id))
        jobs = [Job.from_redis(f) for f in await pipe.execute() if f]
    async with r.pipeline(transaction=False) as pipe:
        for job in jobs:
            for name in job.renders:
                pipe.hgetall(keys.render(job.id, name))
        rows = iter(await pipe.execute())
    return [(job, [Render.from_redis(next(rows)) for _ in job.renders]) for job in jobs]


async def recent_job_ids(r: Redis, limit: int = 200, owner: str | None = None) -> list[str]:
    """Newest first: every job, or one principal's (owner)."""
    key = keys.JOBS if owner is None else keys.jobs_of(owner)
    return [i.decode() for i in await r.zrevrange(key, 0, limit - 1)]


async def missing_blob(r: Redis, refs: list[tuple[str, str]]) -> tuple[str, str] | None:
    """The first (field path, sha256) whose blob is not stored, if any (create_job checks
    again, atomically)."""
    if not refs:
        return None
    async with r.pipeline(transaction=False) as pipe:
        for _path, sha in refs:
            pipe.exists(keys.blob(sha))
        found = await pipe.execute()
    return next(((path, sha) for (path, sha), n in zip(refs, found) if not n), None)


async def grant_blobs(r: Redis, settings: Settings, owner: str, shas) -> None:
    """Record that `owner` may name these blobs by hash. Each grant is refreshed when
    the blob is uploaded or used again, and dropped once older than any blob can live
    unused (job retention plus the unreferenced lifetime) or past the newest
    `max_blob_grants`, so the record stays bounded however much a principal uploads."""
    shas = list(shas)
    if not shas:
        return
    key, now = keys.blobs_of(owner), time.time()
    async with r.pipeline(transaction=False) as pipe:
        pipe.zadd(key, dict.fromkeys(shas, now))
        if settings.job_retention_s:
            pipe.zremrangebyscore(key, "-inf", now - settings.job_retention_s - settings.blob_unreferenced_ttl_s)
        pipe.zremrangebyrank(key, 0, -settings.max_blob_grants - 1)
        await pipe.execute()


def granted(pipe, owner: str, sha: str) -> None:
    """Queue on a pipeline the check that `owner` may name blob `sha` (a score, or None)."""
    pipe.zscore(keys.blobs_of(owner), sha)


async def store_blob(r: Redis, content: bytes, settings: Settings | None = None, sha: str | None = None) -> str:
    """Store uploaded content by its sha256 (computed here unless given); it expires
    unless a job takes it (see above)."""
    sha = sha or hashlib.sha256(content).hexdigest()
    await lua.store_blob(r, settings or Settings(), sha, content)
    return sha
