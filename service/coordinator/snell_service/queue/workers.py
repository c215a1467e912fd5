"""What the service knows of its workers: last heartbeat, current lease, throughput."""
import time

from redis.asyncio import Redis

from . import keys

FORGET_AFTER_S = 3600.0  # workers not seen for an hour drop off the list


async def seen(r: Redis, worker, lease: str | None = None) -> None:
    """Record that a worker called; `lease` is its current lease ("" for none)."""
    if not worker.worker_id:
        return
    now = time.time()
    fields = {"worker_id": worker.worker_id, "host": worker.host, "threads": worker.threads,
              "version": worker.version, "last_seen": repr(now)}
    if lease is not None:
        fields["lease"] = lease
    async with r.pipeline(transaction=False) as pipe:
        pipe.hset(keys.worker(worker.worker_id), mapping=fields)
        pipe.expire(keys.worker(worker.worker_id), int(FORGET_AFTER_S))
        pipe.zadd(keys.WORKERS, {worker.worker_id: now})
        await pipe.execute()


def record_tile(pipe, worker_id: str, pixel_samples: int, seconds: float) -> None:
    """Queue a finished tile on the worker's throughput counters (inside a commit)."""
    if not worker_id:
        return
    key = keys.worker(worker_id)
    pipe.hincrby(key, "tiles_done", 1)
    pipe.hincrby(key, "pixel_samples", pixel_samples)
    pipe.hincrbyfloat(key, "render_seconds", seconds)
    pipe.hset(key, "lease", "")


async def list_workers(r: Redis, lease_timeout_s: float) -> list[dict]:
    now = time.time()
    await r.zremrangebyscore(keys.WORKERS, 0, now - FORGET_AFTER_S)
    ids = await r.zrevrange(keys.WORKERS, 0, -1)
    async with r.pipeline(transaction=False) as pipe:
        for worker_id in ids:
            pipe.hgetall(keys.worker(worker_id.decode()))
        rows = await pipe.execute()
    return [_public(f, now, lease_timeout_s) for f in rows if f]


def _public(f: dict, now: float, lease_timeout_s: float) -> dict:
    get = lambda name, default=b"0": f.get(name.encode(), default)  # noqa: E731
    ago = now - float(get("last_seen"))
    seconds = float(get("render_seconds"))
    state = "lost" if ago > 2 * lease_timeout_s else ("rendering" if get("lease", b"") else "idle")
    return {"worker_id": get("worker_id", b"").decode(), "host": get("host", b"").decode(),
            "threads": int(get("threads")), "last_heartbeat_s_ago": round(ago, 3),
            "tiles_done": int(get("tiles_done")),
            "samples_per_s": int(get("pixel_samples")) / seconds if seconds > 0 else 0.0, "state": state}
