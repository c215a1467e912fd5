"""Lease: hand a worker up to max_tasks tile tasks in one call.

Each pass of a render is a stream of its own with one consumer group, and a
lease is a pending entry of that group, owned by the worker (its consumer).
Several streams rather than one, so that a lease can choose *which* pass to
take: a photon-mapping worker first gets tiles of the passes whose map it holds,
then the oldest pass no live worker builds yet, and only when there is nothing
else steals tiles of a pass another worker builds, and then only as many as end
that pass sooner though the thief builds its map again (pass affinity: each map
is built about once; lua.LEASE's steal_share weighs a build against tiles, from
the render's own tile times). Path-tracing passes are taken in queue order, which
keeps every tile of pass k ahead of pass k+1 and interleaves jobs first in, first out.

A lease also sits in keys.LEASES by its deadline, which heartbeats move on; a
lease whose deadline passed (its worker stopped heartbeating) or that was
handed back (deadline 0) is given to the next caller with attempt + 1, so the
old holder's late result is recognised as stale. Every lease gets a fresh
128-bit secret, and the task record keeps only its hash and the holder.

The whole choice is one Lua script (lua.LEASE). When nothing is leasable the
call waits on keys.DOORBELL, a stream every queued pass and hand-back rings,
with a blocking read on the "blocking" Redis client, and looks for expired
leases again every BLOCK_SLICE_MS.

A worker that is told to stop cancels its Lease call in flight. Tasks the
script granted to a call that was then cancelled never reach the worker, so
they are handed back at once (hand_back_unsent) instead of waiting out the
lease timeout when the cancel lands during the script: its result is awaited
shielded, and handed back when it comes. A cancel that lands after the handler
returned (the reply on its way) is not seen here: that lease is reclaimed after
its timeout, as any lost lease is.
"""
import asyncio
import logging
import time
from dataclasses import dataclass

from redis.asyncio import Redis

from ..core.config import Settings
from ..proto import queue_pb2, scene_pb2
from . import keys, lua, workers
from .records import int_or_none, tile_rect
from .schedule import Schedule

BLOCK_SLICE_MS = 500  # between slices of a blocking wait, look for expired leases again

log = logging.getLogger("snell.lease")
_unsent: set[asyncio.Task] = set()  # hand-backs in progress, referenced until they end


@dataclass(frozen=True)
class Caller:
    """Who calls, as authenticated (principal, and under mTLS the certificate) and
    as the worker says (its id): a lease is usable only by the same caller."""
    principal: str
    worker_id: str

    @property
    def key(self) -> str:
        return f"{self.principal}|{self.worker_id}"


def worker_args(caller: Caller, info: queue_pb2.WorkerInfo) -> list:
    """The worker record fields the scripts' seen() takes, in its order."""
    return [caller.worker_id, caller.principal, info.host[:256], info.threads, info.version[:64],
            info.memory_budget_bytes, info.rss_bytes]


async def lease(r: Redis, blocking: Redis, s: Settings, caller: Caller, request: queue_pb2.LeaseRequest
                ) -> list[queue_pb2.TileTask]:
    """Up to max_tasks tasks for this worker, waiting up to wait_ms for one to be queued."""
    n = max(1, min(request.max_tasks or 1, s.lease_batch_max))
    deadline = time.monotonic() + min(request.wait_ms, s.lease_wait_max_ms) / 1000
    held = [keys.pass_ref(p.job_id, p.render_name, getattr(p, "pass")) for p in request.photon_maps]
    while True:
        secrets_ = [keys.new_secret() for _ in range(n)]
        script = asyncio.ensure_future(lua.lease(
            r, s, caller.key, *worker_args(caller, request.worker), n, len(held), *held,
            *[keys.secret_hash(x) for x in secrets_], repr(workers.live_after(s, time.time()))))
        try:
            granted, bell = await asyncio.shield(script)
        except asyncio.CancelledError:
            script.add_done_callback(lambda done: _unsent_from(r, s, caller, done, secrets_))
            raise
        if granted:
            return [build_task(s, row, secrets_) for row in granted]
        remaining_ms = int((deadline - time.monotonic()) * 1000)
        if remaining_ms <= 0:
            return []
        await blocking.xread({keys.DOORBELL: bell}, count=1, block=max(1, min(remaining_ms, BLOCK_SLICE_MS)))


def _unsent_from(r: Redis, s: Settings, caller: Caller, script: asyncio.Future, secrets_: list[str]) -> None:
    if not script.cancelled() and script.exception() is None:
        hand_back_unsent(r, s, caller, [build_task(s, row, secrets_) for row in script.result()[0]])


def hand_back_unsent(r: Redis, s: Settings, caller: Caller, tasks: list[queue_pb2.TileTask]) -> None:
    """Hand back, in the background, tasks granted to a call that was cancelled
    before its handler returned; free of a try, like a release."""
    if not tasks:
        return

    async def hand_back() -> None:
        for t in tasks:
            task, secret = keys.parse_lease_id(t.lease_id)
            try:
                await lua.hand_back(r, s, caller.key, task.id, t.attempt, keys.secret_hash(secret), "1", "", "",
                                    "tasks_unsent")
            except Exception as e:  # the lease then times out, as it would have without this
                log.warning("could not hand back the unsent lease of %s: %s", task.id, e)
    job = asyncio.ensure_future(hand_back())
    _unsent.add(job)
    job.add_done_callback(_unsent.discard)


def build_task(s: Settings, row: list, secrets_: list[str]) -> queue_pb2.TileTask:
    """The task a worker renders, from a row of the lease script."""
    (task_id, attempt, slot, width, height, tile_size, seed, scene_id, config, cap, budget_kind, budget_value,
     total_units, tail_from, tail_cap) = row
    ref = keys.parse_task_id(task_id.decode())
    x, y, w, h = tile_rect(int(width), int(height), int(tile_size), ref.tile)
    sched = Schedule.of(int(cap), budget_kind.decode(), float(budget_value), int_or_none(total_units),
                        int_or_none(tail_from), int_or_none(tail_cap))
    return queue_pb2.TileTask(
        job_id=ref.job_id, render_name=ref.render, scene_id=scene_id.decode(),
        integrator=scene_pb2.Integrator.FromString(config), tile=queue_pb2.Rect(x=x, y=y, width=w, height=h),
        first=sched.first(ref.pass_index), count=sched.count(ref.pass_index), seed=int(seed), attempt=int(attempt),
        lease_id=keys.lease_id(task_id.decode(), secrets_[int(slot) - 1]), heartbeat_ms=s.heartbeat_ms,
        **{"pass": ref.pass_index})
