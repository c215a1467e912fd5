"""Changes of a lease or a job outside the normal commit: heartbeat, hand-back,
failure, cancel, and the queued -> running transition."""
import time

from redis.asyncio import Redis
from redis.exceptions import WatchError

from ..core.config import Settings
from . import events, keys, workers
from .records import FINAL, Job, Render


async def heartbeat(r: Redis, s: Settings, lease_id: str, attempt: int, worker) -> tuple[bool, str]:
    """Reset the lease's idle time, but only while its attempt is current and its job active."""
    task_key = keys.task(lease_id)
    await workers.seen(r, worker, lease=lease_id)
    async with r.pipeline(transaction=True) as pipe:
        try:
            await pipe.watch(task_key)
            reason, entry = await _lease_problem(pipe, lease_id, attempt)
            if reason:
                return False, reason
            pipe.multi()
            pipe.xclaim(keys.TASKS, keys.GROUP, worker.worker_id, 0, [entry], justid=True)
            await pipe.execute()
        except WatchError:
            return False, "lease reclaimed"
    return True, ""


async def _lease_problem(pipe, lease_id: str, attempt: int) -> tuple[str, str]:
    """Why this lease may not go on ("" if it may), and its stream entry id."""
    status = await pipe.hget(keys.job(lease_id.split("/")[0]), "status")
    if status is None or status.decode() in FINAL:
        return f"job {status.decode() if status else 'gone'}", ""
    task = await pipe.hgetall(keys.task(lease_id))
    if not task:
        return "task already done", ""
    if int(task[b"attempt"]) != attempt:
        return f"lease reclaimed: attempt {int(task[b'attempt'])} is current", ""
    return "", task[b"entry"].decode()


async def hand_back(r: Redis, s: Settings, lease_id: str, attempt: int, worker, costs_try: bool) -> bool:
    """Make the lease claimable at once (XCLAIM ... IDLE past the timeout). A release
    (shutdown) is free; a transient failure costs a try, so a task that keeps
    failing ends its job."""
    task_key = keys.task(lease_id)
    await workers.seen(r, worker, lease="")
    async with r.pipeline(transaction=True) as pipe:
        try:
            await pipe.watch(task_key)
            reason, entry = await _lease_problem(pipe, lease_id, attempt)
            if reason:
                return False
            pipe.multi()
            pipe.hset(task_key, "released", 0 if costs_try else 1)
            idle_ms = int(s.lease_timeout_s * 1000) + 1000
            pipe.xclaim(keys.TASKS, keys.GROUP, worker.worker_id, 0, [entry], idle=idle_ms, justid=True)
            pipe.hincrby(keys.METRICS, "tasks_released" if not costs_try else "tasks_failed_transient", 1)
            await pipe.execute()
        except WatchError:
            return False
    return True


async def set_running(r: Redis, job_id: str, render_name: str) -> None:
    """queued -> running for the render and the job, unless they moved on already."""
    job_key, render_key = keys.job(job_id), keys.render(job_id, render_name)
    async with r.pipeline(transaction=True) as pipe:
        try:
            await pipe.watch(job_key, render_key)
            job_status = (await pipe.hget(job_key, "status") or b"").decode()
            render_status = (await pipe.hget(render_key, "status") or b"").decode()
            pipe.multi()
            if render_status == "queued":
                pipe.hset(render_key, "status", "running")
            if job_status == "queued":
                pipe.hset(job_key, "status", "running")
                pipe.hincrby(keys.JOB_STATUS_COUNTS, "queued", -1)
                pipe.hincrby(keys.JOB_STATUS_COUNTS, "running", 1)
                events.add(pipe, job_id, "status")
            await pipe.execute()
        except WatchError:
            pass  # someone else moved it on: running already, or final


async def fail_job(r: Redis, s: Settings, job_id: str, field: str, message: str) -> bool:
    return await end_job(r, s, job_id, "failed", field, message)


async def cancel_job(r: Redis, s: Settings, job_id: str) -> bool:
    return await end_job(r, s, job_id, "cancelled", "", "")


async def end_job(r: Redis, s: Settings, job_id: str, status: str, field: str, message: str) -> bool:
    """Fail or cancel: final status, queued and leased entries removed, an end event.
    False if the job is unknown or already final."""
    job_key, entries_key = keys.job(job_id), keys.job_entries(job_id)
    while True:
        async with r.pipeline(transaction=True) as pipe:
            try:
                await pipe.watch(job_key, entries_key)
                fields = await pipe.hgetall(job_key)
                if not fields or Job.from_redis(fields).final:
                    return False
                job = Job.from_redis(fields)
                entries = await pipe.hgetall(entries_key)
                pipe.multi()
                _mark_final(pipe, s, job, status, field, message)
                for name in job.renders:
                    pipe.hset(keys.render(job_id, name), mapping={"status": status, "finished_at": repr(time.time())})
                _drop_entries(pipe, job_id, entries)
                await pipe.execute()
                return True
            except WatchError:
                continue


def _drop_entries(pipe, job_id: str, entries: dict) -> None:
    if entries:
        ids = list(entries)
        pipe.xack(keys.TASKS, keys.GROUP, *ids)
        pipe.xdel(keys.TASKS, *ids)
        pipe.delete(*[keys.task(t.decode()) for t in entries.values()])
        pipe.hincrby(keys.METRICS, "tasks_dropped", len(ids))
    pipe.delete(keys.job_entries(job_id))


def _mark_final(pipe, s: Settings, job: Job, status: str, field: str = "", message: str = "") -> None:
    """Queue the job's move to a final status (inside the caller's MULTI)."""
    pipe.hset(keys.job(job.id), mapping={"status": status, "error_field": field, "error_message": message,
                                         "finished_at": repr(time.time())})
    pipe.hincrby(keys.JOB_STATUS_COUNTS, job.status, -1)
    pipe.hincrby(keys.JOB_STATUS_COUNTS, status, 1)
    pipe.srem(keys.active_jobs_of(job.owner), job.id)
    events.add(pipe, job.id, "end")
    if s.job_retention_s:
        for key in keys.job_keys(job.id, job.renders, job.tiles):
            pipe.expire(key, s.job_retention_s)


def mark_job_done(pipe, s: Settings, job: Job) -> None:
    _mark_final(pipe, s, job, "done")


def worker_error_path(field: str, render: Render | None) -> str:
    """A renderer field path made relative to the request body: params of a render
    become renders[i].params.<name>, anything else lies in the scene."""
    if not field:
        return ""
    if field.startswith("params") and render is not None:
        return f"renders[{render.index}].{field}"
    return f"scene.{field}"
