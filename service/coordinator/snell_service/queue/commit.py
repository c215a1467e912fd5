"""Report: commit tile results, exactly once per task, in one Lua script per
call (a ReportMany's results together, each fenced on its own).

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
from redis.exceptions import NoScriptError

from ..core.config import Settings
from ..proto import queue_pb2
from . import keys, lua, progress
from .estimate import REPLICAS, Accumulator, error_sum, packed_size
from .lease import Caller
from .records import tile_rect

MAX_CONFLICTS = 32
STAGE_BYTES = 64 << 10  # blobs from this size are staged, not sent through the commit script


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
    """What one result stores, and what the commit script is given for it."""
    state: str          # the tile's state this was computed from
    acc: bytes | bytearray  # the new accumulator (empty when the result is kept as a delta)
    new_state: str
    field: str          # where its blob is staged: the new accumulator's field, or the delta's
    blob: bytes | bytearray  # the bytes staged there (acc, or the result as a delta)
    replaced: str       # the accumulator field the new one replaces ('' for none, or a delta)
    folded: list[str]   # delta fields merged now
    error: str          # the tile's new error share: '-' unchanged, '' unknown, else "terms squares"
    samples: int        # samples per pixel of the merged tile now
    old_acc: bytes | None = None  # the accumulator it started from

    @property
    def merged(self) -> bool:
        return bool(self.acc)


Outcome = tuple[bool, str] | Denied | Malformed  # (accepted, why not), or what Report would refuse it with


@dataclass
class Entry:
    """One result on its way to the commit script."""
    index: int          # its place in the batch
    caller: Caller
    res: queue_pb2.TileResult
    ref: keys.TaskRef
    proof: str          # the hash of its lease secret
    rect: tuple[int, int, int, int]
    result: Accumulator
    merge: Merge | None = None

    @property
    def key(self) -> tuple:
        return tile_key(self.ref)

    @property
    def pixels(self) -> int:
        return self.rect[2] * self.rect[3]

    def args(self) -> list:
        """Its arguments to lua.COMMIT, in the script's order."""
        m, ref, rect, res = self.merge, self.ref, self.rect, self.res
        event = {"render": ref.render, "index": ref.tile, "x": rect[0], "y": rect[1], "width": rect[2],
                 "height": rect[3], "pass": keys.parse_acc_state(m.new_state).next_pass - 1, "samples": m.samples}
        # A small blob travels in the script's arguments, a big one is staged (staged_commit);
        # as a memoryview, redis-py packs it as a chunk of its own, not copied (hiredis's
        # packer copied every argument into one buffer: 14% of the CPU at tile 64, py-spy).
        return [self.caller.key, ref.id, res.attempt, self.proof, m.state, m.field, m.new_state, m.replaced,
                "acc" if m.merged else "delta",
                len(m.folded), *m.folded, m.error, m.samples, self.pixels * res.count, repr(res.stats.seconds),
                res.stats.photon_maps_built, res.worker_id, json.dumps(event),
                b"" if self.staged else memoryview(m.blob)]

    @property
    def staged(self) -> bool:
        return len(self.merge.blob) >= STAGE_BYTES


async def report(r: Redis, s: Settings, caller: Caller, res: queue_pb2.TileResult) -> tuple[bool, str]:
    """Commit one result; raises Denied or Malformed."""
    (outcome,) = await report_many(r, s, [(caller, res)])
    if isinstance(outcome, Exception):
        raise outcome
    return outcome


async def report_many(r: Redis, s: Settings, items: list[tuple[Caller, queue_pb2.TileResult]]) -> list[Outcome]:
    """Commit results in order, each as report() would, with one script call for
    all of them (measured: per-result round trips were the largest share of the
    coordinator's CPU per task after gRPC). Two results of one tile go in separate
    calls, so that each merge starts from the tile the one before it wrote."""
    outcomes: list[Outcome | None] = [None] * len(items)
    due: dict[tuple[str, str], None] = {}  # renders whose passes_done moved, in order
    cache = accumulators(s)
    entries: list[Entry] = []
    batch: list[Entry] = []
    for i, (caller, res) in enumerate(items):
        try:
            e = await prepare(r, i, caller, res)
        except (Denied, Malformed) as err:
            outcomes[i] = err
            continue
        if e is None:
            outcomes[i] = (False, "job gone")
        else:
            entries.append(e)
    # The tiles this coordinator does not hold, read in one round trip (a big job's tiles
    # cycle through the cache: py-spy had one read per result at 20% of its CPU, tile 16).
    unheld = {e.key: e.ref for e in entries if cache.take(e.key) is None}
    read = await read_tiles(r, list(unheld.values()))
    for e in entries:
        if any(x.key == e.key for x in batch):
            await commit_batch(r, s, batch, outcomes, due)
            batch = []
        e.merge = await merge(r, e.ref, e.result, e.pixels, cache.take(e.key) or read.pop(e.key, None))
        batch.append(e)
    if batch:
        await commit_batch(r, s, batch, outcomes, due)
    for job_id, render in due:
        await progress.advance(r, s, job_id, render)
    return outcomes


async def prepare(r: Redis, i: int, caller: Caller, res: queue_pb2.TileResult) -> Entry | None:
    """The result checked against its task (None when the job is gone)."""
    try:
        ref, secret = keys.parse_lease_id(res.lease_id)
    except ValueError:
        raise Denied("not a lease id") from None
    geometry = await GEOMETRY.get_for(r, ref.job_id)
    if geometry is None:
        return None
    rect = tile_rect(*geometry, ref.tile)
    return Entry(i, caller, res, ref, keys.secret_hash(secret), rect, check_result(res, ref, rect))


async def commit_batch(r: Redis, s: Settings, batch: list[Entry], outcomes: list, due: dict) -> None:
    """One script call for the batch (tiles all distinct); a result whose tile changed
    since its merge is merged again from Redis and committed again."""
    cache = accumulators(s)
    for _ in range(MAX_CONFLICTS):
        replies = await staged_commit(r, s, batch)
        conflicts = []
        for e, (status, detail) in zip(batch, replies):
            status = status.decode()
            if status == "conflict":
                cache.drop(e.key)
                conflicts.append(e)
            elif status == "ok":
                cache.put(e.key, e.merge.acc or e.merge.old_acc, e.merge.new_state)
                if int(detail) >= 0:
                    due[(e.ref.job_id, e.ref.render)] = None
                outcomes[e.index] = (True, "")
            elif status == "denied":
                outcomes[e.index] = Denied(f"lease {e.ref.id} is not held by this worker")
            else:
                outcomes[e.index] = (False, why_dropped(status, detail, e.res.attempt))
        if not conflicts:
            return
        for e in conflicts:
            e.merge = await merge(r, e.ref, e.result, e.pixels)
        batch = conflicts
    raise RuntimeError(f"tile {batch[0].ref.id} kept changing under {MAX_CONFLICTS} merges")


async def staged_commit(r: Redis, s: Settings, batch: list[Entry]) -> list:
    """Staging: a big result's blob goes to Redis by a plain HSET under a field of its own
    (a new version), and the commit script, in the same round trip, adopts it or deletes
    it. Redis copies a script's arguments into Lua and back out: with the HSET and a
    script that takes the name, a 278 KB blob (a 64x64 tile) cost Redis 0.19 ms of CPU
    against 0.58 ms through the arguments, 0.08 against 0.15 ms at 70 KB (tile 32), and
    the same at 17 KB (tile 16), where the extra command costs what the copy saves (the
    queue part of tests/bench measures these, "staging"). So blobs from STAGE_BYTES on
    never pass through Lua; smaller ones travel in the script's arguments, without the
    extra command for the coordinator to send, and the script writes them itself.
    The HSETs and the script need not be one transaction: nobody reads a field before
    the tile's state names it, and the script deletes it on every outcome but 'ok' (a
    coordinator killed between the two leaves its blob until the job's keys expire). A
    NOSCRIPT (Redis restarted, and its script cache with it) runs the script again by
    its source; a staged blob lost in that restart makes the script answer 'conflict',
    and the result is merged again."""
    args = [a for e in batch for a in e.args()]
    staged = [e for e in batch if e.staged]
    if not staged:
        return await lua.commit(r, s, len(batch), *args)
    async with r.pipeline(transaction=False) as pipe:
        for e in staged:
            pipe.hset(keys.accumulators(e.ref.job_id, e.ref.render), e.merge.field, memoryview(e.merge.blob))
        lua.commit.queue_by_sha(pipe, s, len(batch), *args)
        replies = await pipe.execute(raise_on_error=False)
    outcome = replies[-1]
    if isinstance(outcome, NoScriptError):
        return await lua.commit(r, s, len(batch), *args)
    if isinstance(outcome, Exception):
        raise outcome
    for reply in replies[:-1]:
        if isinstance(reply, Exception):
            raise reply
    return outcome


def why_dropped(status: str, detail, attempt: int) -> str:
    if status == "stale":
        return f"stale attempt {attempt}: attempt {int(detail)} is current"
    if status == "done":
        return "done: the task was already committed"
    return detail.decode() if isinstance(detail, bytes) else str(detail)


PAYLOADS = {"sum": 24, "sum_sq": 24, "samples": 4, "replica_sum": 8 * REPLICAS}  # TileResult's sums: bytes per pixel


def check_result(res: queue_pb2.TileResult, ref: keys.TaskRef, rect: tuple[int, int, int, int]) -> Accumulator:
    """The result's sums as arrays (views of its bytes), if they fit the task's tile."""
    t = res.tile
    if (t.x, t.y, t.width, t.height) != rect:
        raise Malformed(f"tile: ({t.x}, {t.y}, {t.width}x{t.height}) is not the task's tile {rect}")
    if getattr(res, "pass") != ref.pass_index:
        raise Malformed(f"pass: {getattr(res, 'pass')} is not the task's pass {ref.pass_index}")
    pixels = rect[2] * rect[3]
    parts = {name: getattr(res, name) for name in PAYLOADS}  # read once: each read of a bytes field copies it
    for name, per_pixel in PAYLOADS.items():
        if len(parts[name]) != per_pixel * pixels:
            raise Malformed(f"{name}: {len(parts[name])} bytes for a tile of {pixels} pixels "
                            f"({per_pixel} per pixel)")
    acc = Accumulator.from_parts(parts["sum"], parts["sum_sq"], parts["samples"], parts["replica_sum"])
    if not (np.isfinite(acc.sum).all() and np.isfinite(acc.sum_sq).all() and np.isfinite(acc.replicas).all()):
        raise Malformed("sum: NaN or infinite values (a worker must count and zero them where it splats)")
    return acc


async def merge(r: Redis, ref: keys.TaskRef, result: Accumulator, pixels: int,
                cached: tuple[bytes | None, str] | None = None) -> Merge:
    """Merge the result into the tile's accumulator if its pass is the next one (with any
    later passes kept aside that it makes contiguous), else keep it aside. `cached`:
    the tile as this coordinator last wrote it, instead of reading it."""
    ak = keys.accumulators(ref.job_id, ref.render)
    acc_bytes, state = cached or (await read_tiles(r, [ref]))[tile_key(ref)]
    tile = keys.parse_acc_state(state)
    version = keys.new_version()
    if ref.pass_index != tile.next_pass:
        pending = dict(tile.pending)
        pending[ref.pass_index] = version
        return Merge(state, b"", keys.acc_state(tile.next_pass, pending.items(), tile.version),
                     keys.delta_field(ref.tile, ref.pass_index, version), result.to_bytes(), "", [], "-", 0,
                     acc_bytes)
    passes = {p for p, _ in tile.pending}
    chain = []
    while tile.next_pass + 1 + len(chain) in passes:
        chain.append(tile.next_pass + 1 + len(chain))
    if acc_bytes is not None and len(acc_bytes) != packed_size(pixels):
        raise RuntimeError(f"accumulator of tile {ref.id} has {len(acc_bytes)} bytes")
    packed, acc = summed(acc_bytes, result, pixels)
    folded = tile.delta_fields(ref.tile, chain)
    if folded:
        for delta in await r.hmget(ak, *folded):
            add_into(acc, Accumulator.from_bytes(delta, pixels), acc)
    new_next = tile.next_pass + 1 + len(chain)
    err = error_sum(acc)
    field = keys.acc_field(ref.tile, version)
    return Merge(state, packed, keys.acc_state(new_next, [(p, v) for p, v in tile.pending if p > new_next], version),
                 field, packed, tile.acc_field(ref.tile) or "", folded,
                 "" if err is None else f"{err[0]!r} {err[1]!r}", int(acc.samples.max()), acc_bytes)


def tile_key(ref: keys.TaskRef) -> tuple[str, str, int]:
    """A tile's key in the Accumulators cache and in read_tiles."""
    return ref.job_id, ref.render, ref.tile


async def read_tiles(r: Redis, refs: list[keys.TaskRef]) -> dict[tuple, tuple[bytes | None, str]]:
    """(job, render, tile) -> the tile's accumulator and state in Redis: the states, then
    the accumulators they name, each in one round trip. A commit between the two
    (another coordinator's) deletes the field a state named: that tile reads as its
    state with no sums, and the commit script's state check answers 'conflict'."""
    if not refs:
        return {}
    async with r.pipeline(transaction=False) as pipe:
        for ref in refs:
            pipe.hget(keys.accumulators(ref.job_id, ref.render), keys.acc_state_field(ref.tile))
        states = [state.decode() if state else "" for state in await pipe.execute()]
    fields = [keys.parse_acc_state(state).acc_field(ref.tile) for ref, state in zip(refs, states)]
    async with r.pipeline(transaction=False) as pipe:
        for ref, field in zip(refs, fields):
            if field:
                pipe.hget(keys.accumulators(ref.job_id, ref.render), field)
        sums = iter(await pipe.execute())
    return {tile_key(ref): (next(sums) if field else None, state)
            for ref, state, field in zip(refs, states, fields)}


def summed(acc_bytes: bytes | None, result: Accumulator, pixels: int) -> tuple[bytearray, Accumulator]:
    """The tile's accumulator plus the result, added straight into one packed buffer
    (the accumulator's stored form) and the arrays that view it: the same floats as
    Accumulator.plus then to_bytes, without their per-array copies and join (py-spy:
    to_bytes and plus were 8% of the coordinator's CPU at tile 64)."""
    packed = bytearray(packed_size(pixels))  # zeros: the accumulator of a tile with none yet
    out = Accumulator.from_bytes(packed, pixels)
    add_into(out if acc_bytes is None else Accumulator.from_bytes(acc_bytes, pixels), result, out)
    return packed, out


def add_into(a: Accumulator, b: Accumulator, out: Accumulator) -> None:
    for x, y, o in ((a.sum, b.sum, out.sum), (a.sum_sq, b.sum_sq, out.sum_sq), (a.samples, b.samples, out.samples),
                    (a.replicas, b.replicas, out.replicas)):
        np.add(x, y, out=o)
