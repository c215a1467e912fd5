"""Lease: hand a worker one tile task.

A lease is a pending entry of the consumer group. First, entries idle longer
than the lease timeout (their worker stopped heartbeating, or handed them back)
are reclaimed with XAUTOCLAIM and get attempt + 1, so the old worker's late
result is recognised as stale; then new entries are read with XREADGROUP BLOCK.
An entry whose task is done or whose job is final is acknowledged and skipped.
"""
import time
from dataclasses import dataclass

from redis.asyncio import Redis
from redis.exceptions import ResponseError, WatchError

from ..core.config import Settings
from ..proto import queue_pb2, scene_pb2
from . import control, keys, workers
from .records import Job, Render
from .store import ensure_group, load_job

BLOCK_SLICE_MS = 500  # between slices of a blocking read, look for expired leases again


@dataclass
class Entry:
    id: str
    job_id: str
    render: str
    pass_index: int
    tile: int
    reclaimed: bool

    @property
    def task_id(self) -> str:
        return keys.task_id(self.job_id, self.render, self.pass_index, self.tile)


async def lease(r: Redis, s: Settings, worker: queue_pb2.WorkerInfo, wait_ms: int) -> queue_pb2.TileTask | None:
    """One task for this worker, waiting up to wait_ms for one to be queued."""
    deadline = time.monotonic() + min(wait_ms, s.lease_wait_max_ms) / 1000
    await workers.seen(r, worker, lease="")  # one tile at a time: asking means holding none
    while True:
        entry = await reclaim_expired(r, s, worker.worker_id)
        if entry is None:
            remaining_ms = int((deadline - time.monotonic()) * 1000)
            entry = await read_new(r, worker.worker_id, max(1, min(remaining_ms, BLOCK_SLICE_MS)))
        if entry is not None:
            task = await accept(r, s, entry, worker)
            if task is not None:
                await workers.seen(r, worker, lease=task.lease_id)
                return task
        elif time.monotonic() >= deadline:
            return None


async def reclaim_expired(r: Redis, s: Settings, consumer: str) -> Entry | None:
    """Take over one entry idle longer than the lease timeout, if there is one."""
    cursor = "0-0"
    while True:
        cursor, claimed, _deleted = await _group_call(
            r, r.xautoclaim, keys.TASKS, keys.GROUP, consumer, int(s.lease_timeout_s * 1000), cursor, count=1)
        if claimed:
            return _entry(claimed[0], reclaimed=True)
        if cursor in (b"0-0", "0-0"):
            return None


async def read_new(r: Redis, consumer: str, block_ms: int) -> Entry | None:
    reply = await _group_call(r, r.xreadgroup, keys.GROUP, consumer, {keys.TASKS: ">"}, count=1, block=block_ms)
    if not reply:
        return None
    _stream, entries = reply[0]
    return _entry(entries[0], reclaimed=False) if entries else None


async def _group_call(r: Redis, call, *args, **kwargs):
    """Run a consumer-group command, recreating the group if Redis lost it (NOGROUP)."""
    try:
        return await call(*args, **kwargs)
    except ResponseError as e:
        if "NOGROUP" not in str(e):
            raise
        await ensure_group(r)
        return await call(*args, **kwargs)


def _entry(item, reclaimed: bool) -> Entry:
    entry_id, fields = item
    f = {k.decode(): v.decode() for k, v in fields.items()}
    return Entry(entry_id.decode(), f["job"], f["render"], int(f["pass"]), int(f["tile"]), reclaimed)


async def accept(r: Redis, s: Settings, entry: Entry, worker: queue_pb2.WorkerInfo) -> queue_pb2.TileTask | None:
    """Turn a delivered entry into a task, or drop it if there is nothing left to do."""
    job = await load_job(r, entry.job_id)
    if job is None or job.final:
        await drop_entry(r, entry)
        return None
    attempt = await take_attempt(r, s, entry)
    if attempt == GONE:
        await drop_entry(r, entry)
    if attempt in (GONE, OUT_OF_TRIES):
        return None
    render = Render.from_redis(await r.hgetall(keys.render(job.id, entry.render)))
    await mark_started(r, job, render, worker)
    return build_task(s, job, render, entry, attempt)


async def drop_entry(r: Redis, entry: Entry) -> None:
    async with r.pipeline(transaction=True) as pipe:
        pipe.xack(keys.TASKS, keys.GROUP, entry.id)
        pipe.xdel(keys.TASKS, entry.id)
        pipe.hdel(keys.job_entries(entry.job_id), entry.id)
        await pipe.execute()


GONE, OUT_OF_TRIES = -1, -2


async def take_attempt(r: Redis, s: Settings, entry: Entry) -> int:
    """The attempt this delivery renders. A reclaimed task gets attempt + 1 (and a lost
    lease, unlike a hand-back, costs a try), watched so that a task committed
    meanwhile is seen as gone rather than brought back to life."""
    task_key = keys.task(entry.task_id)
    while True:
        async with r.pipeline(transaction=True) as pipe:
            try:
                await pipe.watch(task_key)
                task = await pipe.hgetall(task_key)
                if not task:
                    return GONE
                attempt, tries = int(task[b"attempt"]), int(task[b"tries"])
                if not entry.reclaimed:
                    return attempt
                released = task.get(b"released") == b"1"
                attempt, tries = attempt + 1, tries + (0 if released else 1)
                pipe.multi()
                pipe.hset(task_key, mapping={"attempt": attempt, "tries": tries, "released": 0})
                pipe.hincrby(keys.METRICS, "tasks_handed_back" if released else "tasks_reclaimed", 1)
                await pipe.execute()
                break
            except WatchError:
                continue
    if tries >= s.max_tries:
        await control.fail_job(r, s, entry.job_id, "", f"tile {entry.tile} of render {entry.render!r} pass "
                               f"{entry.pass_index} was lost {tries} times (max_tries {s.max_tries})")
        return OUT_OF_TRIES
    return attempt


async def mark_started(r: Redis, job: Job, render: Render, worker: queue_pb2.WorkerInfo) -> None:
    """Count the lease; the first one makes the job and the render running."""
    now = time.time()
    async with r.pipeline(transaction=True) as pipe:
        pipe.hincrby(keys.job(job.id), "leases", 1)
        pipe.hincrby(keys.METRICS, "tasks_leased", 1)
        pipe.hsetnx(keys.render(job.id, render.name), "started_at", repr(now))
        await pipe.execute()
    if render.status == "queued":
        await control.set_running(r, job.id, render.name)


def build_task(s: Settings, job: Job, render: Render, entry: Entry, attempt: int) -> queue_pb2.TileTask:
    """The task a worker renders; pm's schedule has cap 1, so its pass k is units [k, k+1)."""
    x, y, w, h = job.tile_rect(entry.tile)
    sched = render.schedule
    task = queue_pb2.TileTask(
        job_id=job.id, render_name=render.name, scene_id=job.scene_id,
        integrator=scene_pb2.Integrator.FromString(render.config), tile=queue_pb2.Rect(x=x, y=y, width=w, height=h),
        first=sched.first(entry.pass_index), count=sched.count(entry.pass_index), seed=job.seed,
        attempt=attempt, lease_id=entry.task_id, heartbeat_ms=s.heartbeat_ms, **{"pass": entry.pass_index})
    return task
