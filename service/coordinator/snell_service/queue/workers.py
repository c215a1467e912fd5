"""What the service knows of its workers: last call, leases held, memory, throughput.

Workers are recorded by the lease and heartbeat scripts (lua.py: seen()); this
module reads the records and decides what a job may ask of the workers."""
import time

from redis.asyncio import Redis

from ..core.config import Settings
from ..errors import InputError
from . import keys
from .spec import JobSpec

FORGET_AFTER_S = 3600.0  # workers not seen for an hour drop off the list

# Bytes a photon map takes per photon emitted: the Photon record (48 bytes) times
# the photons stored per photon emitted, plus the kd-tree. `snell info --integrator
# pm` measures 13.6 (glass), 60.9 (cornell) and 92.3 (underwater) on the example
# scenes, whose stored/emitted ratios are 0.23, 1.05 and 1.59; this allows a scene
# that stores 1.65 photons per photon emitted. tests/service/test_workers.py checks
# it against snell info.
PHOTON_MAP_BYTES_PER_PHOTON = 96


def photon_map_bytes(photons_per_pass: int) -> int:
    return photons_per_pass * PHOTON_MAP_BYTES_PER_PHOTON


def live_after(s: Settings, now: float) -> float:
    """Workers that called since this time count as registered: an idle worker calls
    Lease at least every lease_wait_max_ms, a busy one heartbeats."""
    return now - max(3 * s.lease_timeout_s, 2 * s.lease_wait_max_ms / 1000)


async def live_workers(r: Redis, s: Settings) -> dict[str, int]:
    """Worker id -> memory budget in bytes (0: not reported) of the workers seen lately."""
    ids = [i.decode() for i in await r.zrangebyscore(keys.WORKERS, live_after(s, time.time()), "+inf")]
    if not ids:
        return {}
    async with r.pipeline(transaction=False) as pipe:
        for worker_id in ids:
            pipe.hget(keys.worker(worker_id), "memory_budget_bytes")
        budgets = await pipe.execute()
    return {i: int(b or 0) for i, b in zip(ids, budgets)}


async def smallest_memory_budget(r: Redis, s: Settings) -> int | None:
    """The smallest memory budget any live worker reported, or None when none did."""
    budgets = [b for b in (await live_workers(r, s)).values() if b > 0]
    return min(budgets) if budgets else None


def check_photon_maps(spec: JobSpec, smallest_budget: int | None) -> None:
    """A photon-mapping render whose map cannot fit the smallest worker's budget is
    refused: that worker would fail it, or grow past its budget."""
    if smallest_budget is None:
        return
    for i, render in enumerate(spec.renders):
        if render.config.WhichOneof("kind") != "pm":
            continue
        photons = render.config.pm.photons_per_pass
        need = photon_map_bytes(photons)
        if need > smallest_budget:
            fits = smallest_budget // PHOTON_MAP_BYTES_PER_PHOTON
            raise InputError(f"renders[{i}].params.photons_per_pass",
                             f"a map of {photons} photons takes about {need / 2**20:.0f} MiB, more than the smallest "
                             f"worker's memory budget ({smallest_budget / 2**20:.0f} MiB); at most {fits} fit")


async def check_photon_maps_fit(r: Redis, s: Settings, spec: JobSpec) -> int:
    """Refuse a job whose photon maps no live worker can hold; returns the number of live workers."""
    live = await live_workers(r, s)
    budgets = [b for b in live.values() if b > 0]
    check_photon_maps(spec, min(budgets) if budgets else None)
    return len(live)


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
    state = "lost" if ago > 2 * lease_timeout_s else ("rendering" if int(get("leases")) > 0 else "idle")
    return {"worker_id": get("worker_id", b"").decode(), "host": get("host", b"").decode(),
            "threads": int(get("threads")), "last_heartbeat_s_ago": round(ago, 3),
            "tiles_done": int(get("tiles_done")),
            "samples_per_s": int(get("pixel_samples")) / seconds if seconds > 0 else 0.0, "state": state,
            "memory_budget_bytes": int(get("memory_budget_bytes")), "rss_bytes": int(get("rss_bytes"))}
