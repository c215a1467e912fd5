"""Report: commit a tile result, exactly once per task, in one Lua script.

The script (lua.COMMIT) fences the result: it counts only if the caller holds
the lease (its secret and worker) at the task's current attempt and the job is
not over; a result of a reclaimed lease, a retried Report and a result for a
finished job are dropped and counted (results_stale_dropped). In the same
atomic step it stores the sums, retires the task (XACK, XDEL, its record and
lease), moves the progress counters, adds the tile event and moves passes_done
over every complete pass.

Where the sums are merged, measured (tests/bench/harness/queue_sim.py, and
py-spy on a coordinator under load): Lua cannot add float64 arrays cheaply, and
the coordinator's CPU went to Redis round trips (socket writes and reply
parsing were about half of it under WATCH/MULTI, numpy well under 1%). So the
merge is numpy on the coordinator, one read ahead of the script, and the script
swaps the tile's accumulator only if the tile's state is the one the merge was
computed from (else it answers 'conflict' and the merge is done again: two
results of one tile in flight at once, rare). A tile's passes are merged in
pass order, whatever order they arrive in: a pass that arrives before an
earlier one is stored aside as a delta and folded in when the gap closes. So
the merged sums of a tile are ((p0 + p1) + p2) + ..., the order the CLI adds
its passes in, and do not depend on which worker committed what when.
"""
import json
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from redis.asyncio import Redis

from ..core.config import Settings
from ..proto import queue_pb2
from . import keys, lua, progress
from .estimate import REPLICAS, Accumulator, error_sum, packed_size
from .lease import Caller
from .records import tile_rect

MAX_CONFLICTS = 32


class Denied(Exception):
    """The caller does not hold this lease (forged, or another worker's): PERMISSION_DENIED."""


class Malformed(Exception):
    """The result does not fit its task: INVALID_ARGUMENT."""


class Geometry(OrderedDict):
    """Job id -> (width, height, tile_size): immutable once a job exists, so cached (LRU)."""
    SIZE = 4096

    async def get_for(self, r: Redis, job_id: str) -> tuple[int, int, int] | None:
        if job_id in self:
            self.move_to_end(job_id)
            return self[job_id]
        w, h, t = await r.hmget(keys.job(job_id), "width", "height", "tile_size")
        if w is None:
            return None
        self[job_id] = (int(w), int(h), int(t))
        if len(self) > self.SIZE:
            self.popitem(last=False)
        return self[job_id]


GEOMETRY = Geometry()


class Accumulators(OrderedDict):
    """(job, render, tile) -> (accumulator bytes, state) as this coordinator last wrote
    them, bounded in bytes (LRU), so a commit need not read the tile back first. Only
    a hint: the commit script swaps the sums only if the tile's state in Redis is the
    one the merge started from (states never repeat: the next pass only grows), and
    a conflict reads the tile from Redis."""

    def __init__(self, max_bytes: int):
        super().__init__()
        self.max_bytes, self.bytes = max_bytes, 0

    def put(self, key: tuple, acc: bytes | None, state: str) -> None:
        self.drop(key)
        size = len(acc or b"")
        if size > self.max_bytes:
            return
        self[key] = (acc, state)
        self.bytes += size
        while self.bytes > self.max_bytes:
            _, (old, _state) = self.popitem(last=False)
            self.bytes -= len(old or b"")

    def take(self, key: tuple) -> tuple[bytes | None, str] | None:
        if key in self:
            self.move_to_end(key)
            return self[key]
        return None

    def drop(self, key: tuple) -> None:
        old = self.pop(key, None)
        if old is not None:
            self.bytes -= len(old[0] or b"")


ACCUMULATORS: Accumulators | None = None


def accumulators(s: Settings) -> Accumulators:
    global ACCUMULATORS
    if ACCUMULATORS is None or ACCUMULATORS.max_bytes != s.accumulator_cache_bytes:
        ACCUMULATORS = Accumulators(s.accumulator_cache_bytes)
    return ACCUMULATORS


@dataclass
class Merge:
    """What the commit script is given for one result."""
    state: str          # the tile's state this was computed from
    acc: bytes          # the new accumulator ('' when the result is kept as a delta)
    new_state: str
    delta_field: str    # where the delta goes ('' when merged)
    delta: bytes
    folded: list[str]   # delta fields merged now
    error: str          # the tile's new error share: '-' unchanged, '' unknown, else "terms squares"
    samples: int        # samples per pixel of the merged tile now
    old_acc: bytes | None = None  # the accumulator it started from


async def report(r: Redis, s: Settings, caller: Caller, res: queue_pb2.TileResult) -> tuple[bool, str]:
    try:
        ref, secret = keys.parse_lease_id(res.lease_id)
    except ValueError:
        raise Denied("not a lease id") from None
    geometry = await GEOMETRY.get_for(r, ref.job_id)
    if geometry is None:
        return False, "job gone"
    rect = tile_rect(*geometry, ref.tile)
    result = check_result(res, ref, rect)
    proof = keys.secret_hash(secret)
    cache, key = accumulators(s), (ref.job_id, ref.render, ref.tile)
    for _ in range(MAX_CONFLICTS):
        m = await merge(r, ref, result, rect[2] * rect[3], cache.take(key))
        event = {"render": ref.render, "index": ref.tile, "x": rect[0], "y": rect[1], "width": rect[2],
                 "height": rect[3], "pass": keys.parse_acc_state(m.new_state)[0] - 1, "samples": m.samples}
        status, detail = await lua.commit(
            r, s, caller.key, ref.id, res.attempt, proof, m.state, m.acc, m.new_state, m.delta_field, m.delta,
            len(m.folded), *m.folded, m.error, m.samples, rect[2] * rect[3] * res.count, repr(res.stats.seconds),
            res.stats.photon_maps_built, res.worker_id, json.dumps(event))
        status = status.decode()
        if status == "conflict":
            cache.drop(key)
            continue
        if status == "ok":
            cache.put(key, m.acc or m.old_acc, m.new_state)
            if int(detail) >= 0:
                await progress.advance(r, s, ref.job_id, ref.render)
            return True, ""
        if status == "denied":
            raise Denied(f"lease {ref.id} is not held by this worker")
        return False, why_dropped(status, detail, res.attempt)
    raise RuntimeError(f"tile {ref.id} kept changing under {MAX_CONFLICTS} merges")


def why_dropped(status: str, detail, attempt: int) -> str:
    if status == "stale":
        return f"stale attempt {attempt}: attempt {int(detail)} is current"
    if status == "done":
        return "done: the task was already committed"
    return detail.decode() if isinstance(detail, bytes) else str(detail)


def check_result(res: queue_pb2.TileResult, ref: keys.TaskRef, rect: tuple[int, int, int, int]) -> Accumulator:
    """The result's sums as arrays (views of its bytes), if they fit the task's tile."""
    t = res.tile
    if (t.x, t.y, t.width, t.height) != rect:
        raise Malformed(f"tile: ({t.x}, {t.y}, {t.width}x{t.height}) is not the task's tile {rect}")
    if getattr(res, "pass") != ref.pass_index:
        raise Malformed(f"pass: {getattr(res, 'pass')} is not the task's pass {ref.pass_index}")
    pixels = rect[2] * rect[3]
    for name, per_pixel in (("sum", 24), ("sum_sq", 24), ("samples", 4), ("replica_sum", 8 * REPLICAS)):
        if len(getattr(res, name)) != per_pixel * pixels:
            raise Malformed(f"{name}: {len(getattr(res, name))} bytes for a tile of {pixels} pixels "
                            f"({per_pixel} per pixel)")
    acc = Accumulator.from_parts(res.sum, res.sum_sq, res.samples, res.replica_sum)
    if not (np.isfinite(acc.sum).all() and np.isfinite(acc.sum_sq).all() and np.isfinite(acc.replicas).all()):
        raise Malformed("sum: NaN or infinite values (a worker must count and zero them where it splats)")
    return acc


async def merge(r: Redis, ref: keys.TaskRef, result: Accumulator, pixels: int,
                cached: tuple[bytes | None, str] | None = None) -> Merge:
    """Merge the result into the tile's accumulator if its pass is the next one (with any
    later passes kept aside that it makes contiguous), else keep it aside. `cached`:
    the tile as this coordinator last wrote it, instead of reading it."""
    ak = keys.accumulators(ref.job_id, ref.render)
    if cached is None:
        acc_bytes, raw_state = await r.hmget(ak, keys.acc_field(ref.tile), keys.acc_state_field(ref.tile))
        state = raw_state.decode() if raw_state else ""
    else:
        acc_bytes, state = cached
    next_pass, pending = keys.parse_acc_state(state)
    if ref.pass_index != next_pass:
        kept = sorted(set(pending) | {ref.pass_index})
        return Merge(state, b"", keys.acc_state(next_pass, kept), keys.delta_field(ref.tile, ref.pass_index),
                     result.to_bytes(), [], "-", 0, acc_bytes)
    chain = []
    while next_pass + 1 + len(chain) in pending:
        chain.append(next_pass + 1 + len(chain))
    if acc_bytes is not None and len(acc_bytes) != packed_size(pixels):
        raise RuntimeError(f"accumulator of tile {ref.id} has {len(acc_bytes)} bytes")
    acc = Accumulator.from_bytes(acc_bytes, pixels).plus(result)
    folded = [keys.delta_field(ref.tile, p) for p in chain]
    if folded:
        for delta in await r.hmget(ak, *folded):
            acc = acc.plus(Accumulator.from_bytes(delta, pixels))
    new_next = next_pass + 1 + len(chain)
    err = error_sum(acc)
    return Merge(state, acc.to_bytes(), keys.acc_state(new_next, [p for p in pending if p > new_next]), "", b"",
                 folded, "" if err is None else f"{err[0]!r} {err[1]!r}", int(acc.samples.max()), acc_bytes)
