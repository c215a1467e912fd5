"""Prometheus text of the queue's state; every number comes from Redis, so any
coordinator answers the same."""
import time

from redis.asyncio import Redis

from . import keys, workers
from .status import JobStatus

COUNTERS = {  # name in the METRICS hash -> help text
    "tasks_enqueued": "tile tasks queued",
    "tasks_leased": "leases handed out (first deliveries and reclaims)",
    "tasks_done": "tile results committed",
    "tasks_reclaimed": "leases reclaimed after their worker stopped heartbeating",
    "tasks_handed_back": "leases handed back by a worker (shutdown) and re-leased",
    "tasks_released": "leases released by workers",
    "tasks_unsent": "leases granted to a Lease call its worker cancelled (it was stopping), handed back at once",
    "tasks_failed_transient": "tasks a worker failed for a reason other than its input",
    "tasks_dropped": "queued or leased tasks dropped because their job was cancelled or failed",
    "results_stale_dropped": "results dropped: stale attempt, duplicate, or job over",
    "requests_denied": "queue calls refused: a lease the caller does not hold, or a scene or blob of no task it holds",
}
STATUSES = tuple(s.value for s in JobStatus)
RATE_WINDOW_S = 60


async def snapshot(r: Redis, lease_timeout_s: float) -> dict:
    now = time.time()
    buckets = [keys.tiles_rate(int(now // 10) - i) for i in range(1, RATE_WINDOW_S // 10 + 1)]
    async with r.pipeline(transaction=False) as pipe:
        pipe.hgetall(keys.METRICS)
        pipe.hgetall(keys.JOB_STATUS_COUNTS)
        pipe.hget(keys.GAUGES, "tasks_queued")
        pipe.zcard(keys.LEASES)
        pipe.mget(buckets)
        counters, statuses, queued, leased, rates = await pipe.execute(raise_on_error=False)
    states = [w["state"] for w in await workers.list_workers(r, lease_timeout_s)]
    return {
        "counters": {k.decode(): int(v) for k, v in (counters or {}).items()},
        "jobs": {s: int((statuses or {}).get(s.encode(), 0)) for s in STATUSES},
        "queued": max(0, int(queued or 0)),
        "leased": leased if isinstance(leased, int) else 0,
        "tiles_per_s": sum(int(v) for v in rates if v) / RATE_WINDOW_S if isinstance(rates, list) else 0.0,
        "workers": {s: states.count(s) for s in ("rendering", "idle", "lost")},
    }


def prometheus(snap: dict) -> str:
    lines = []

    def metric(name: str, kind: str, help_: str, samples: list[tuple[str, float]]) -> None:
        lines.extend([f"# HELP snell_{name} {help_}", f"# TYPE snell_{name} {kind}"])
        lines.extend(f"snell_{name}{labels} {value}" for labels, value in samples)

    metric("tasks_queued", "gauge", "tile tasks waiting for a worker", [("", snap["queued"])])
    metric("tasks_leased", "gauge", "tile tasks leased to a worker now", [("", snap["leased"])])
    for name, help_ in COUNTERS.items():
        metric(f"{name}_total", "counter", help_, [("", snap["counters"].get(name, 0))])
    metric("jobs", "gauge", "jobs by status", [(f'{{status="{s}"}}', n) for s, n in snap["jobs"].items()])
    metric("tiles_per_second", "gauge", f"tiles committed per second over the last {RATE_WINDOW_S} s",
           [("", snap["tiles_per_s"])])
    metric("workers", "gauge", "workers by state", [(f'{{state="{s}"}}', n) for s, n in snap["workers"].items()])
    return "\n".join(lines) + "\n"
