"""Report: commit a tile result, exactly once per task.

A result counts only if its attempt is the task's current one and the task is
not done yet; otherwise it is dropped and counted (results_stale_dropped), so a
result from a reclaimed lease, or a retried Report, is never added twice. The
merge, the task's removal, XACK, the progress counters, the next pass of the
window and the tile event all happen in one optimistic WATCH/MULTI transaction,
retried on conflict.
"""
import json
import math
import time

import numpy as np
from redis.asyncio import Redis
from redis.exceptions import WatchError

from ..core.config import Settings
from ..proto import queue_pb2
from . import control, events, keys, workers
from .estimate import Accumulator, error_sum
from .records import Job, Render
from .schedule import MIN_UNITS_FOR_TARGET, plan
from .store import max_units
from .tasks import apply_plan


class Stale(Exception):
    """The result does not count: reclaimed lease, task done, job over."""


async def report(r: Redis, s: Settings, res: queue_pb2.TileResult) -> tuple[bool, str]:
    parts = res.lease_id.split("/")
    if len(parts) != 4 or not (parts[2].isdigit() and parts[3].isdigit()):
        return await _drop(r, f"unknown lease {res.lease_id!r}")
    job_id, name, pass_index, tile = parts[0], parts[1], int(parts[2]), int(parts[3])
    while True:
        try:
            await _commit_once(r, s, res, job_id, name, pass_index, tile)
            return True, ""
        except WatchError:
            continue
        except Stale as e:
            return await _drop(r, str(e))


async def _drop(r: Redis, reason: str) -> tuple[bool, str]:
    await r.hincrby(keys.METRICS, "results_stale_dropped", 1)
    return False, reason


async def _commit_once(r: Redis, s: Settings, res, job_id: str, name: str, pass_index: int, tile: int) -> None:
    task_key, acc_key = keys.task(res.lease_id), keys.accumulator(job_id, name, tile)
    render_key, job_key = keys.render(job_id, name), keys.job(job_id)
    async with r.pipeline(transaction=True) as pipe:
        await pipe.watch(task_key, acc_key, render_key, job_key)
        task, job_f, render_f = await pipe.hgetall(task_key), await pipe.hgetall(job_key), await pipe.hgetall(render_key)
        _check_current(task, res, job_f)
        job, render = Job.from_redis(job_f), Render.from_redis(render_f)
        x, y, w, h = job.tile_rect(tile)
        acc = Accumulator.from_redis(await pipe.hgetall(acc_key), w * h)
        acc.add(*_arrays(res, w * h))
        new_err = error_sum(acc)
        _update_error(render, await pipe.hget(keys.tile_errors(job_id, name), str(tile)), new_err)
        completed = _count_tile(render, pass_index)
        if completed:
            await _exact_error(pipe, render, tile, new_err)
        now = time.time()

        pipe.multi()
        pipe.hset(acc_key, mapping=acc.to_redis())
        pipe.hset(keys.tile_errors(job_id, name), str(tile), "" if new_err is None else repr(new_err))
        _retire_task(pipe, job_id, res.lease_id, task)
        _write_progress(pipe, render, pass_index, completed)
        _count_metrics(pipe, res, w * h, now)
        events.add(pipe, job_id, "tile", {  # before the status and end events this commit may cause
            "render": name, "index": tile, "x": x, "y": y, "width": w, "height": h, "pass": pass_index,
            "samples": int(acc.samples.max()), "elapsed_s": render.elapsed(now), "rel_error": render.rel_error})
        if completed:
            _pass_done(pipe, s, job, job_f, render, now)
        await pipe.execute()


def _check_current(task: dict, res, job_f: dict) -> None:
    if not task:
        raise Stale("task already done")
    if int(task[b"attempt"]) != res.attempt:
        raise Stale(f"stale attempt {res.attempt}: attempt {int(task[b'attempt'])} is current")
    if not job_f or Job.from_redis(job_f).final:
        raise Stale("job is over")


def _arrays(res, pixels: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if len(res.sum) != 3 * pixels or len(res.sum_sq) != 3 * pixels or len(res.samples) != pixels:
        raise Stale(f"malformed result: {len(res.sum)} sums, {len(res.samples)} counts for {pixels} pixels")
    return (np.asarray(res.sum, np.float64), np.asarray(res.sum_sq, np.float64),
            np.asarray(res.samples, np.uint64))


def _update_error(render: Render, old: bytes | None, new: float | None) -> None:
    """Keep the render's running error sum: replace this tile's old share by its new one."""
    if old not in (None, b""):
        render.err_sum -= float(old)
    else:
        render.err_unknown -= 1
    if new is None:
        render.err_unknown += 1
    else:
        render.err_sum += new


async def _exact_error(pipe, render: Render, tile: int, new: float | None) -> None:
    """At a pass's end, sum the tiles' shares afresh, so the running sum cannot drift."""
    shares = {k.decode(): v.decode() for k, v in (await pipe.hgetall(keys.tile_errors(render.job_id, render.name))).items()}
    shares[str(tile)] = "" if new is None else repr(new)
    known = [float(v) for v in shares.values() if v]
    render.err_sum = math.fsum(known)
    render.err_unknown = render.tiles - len(known)


def _count_tile(render: Render, pass_index: int) -> list[int]:
    """Count the tile in its pass; returns the passes that became complete, in order."""
    render.done_in_pass[pass_index] = render.done_in_pass.get(pass_index, 0) + 1
    completed = []
    while render.done_in_pass.get(render.passes_done, 0) >= render.tiles:
        completed.append(render.passes_done)
        render.passes_done += 1
    return completed


def _retire_task(pipe, job_id: str, task_id: str, task: dict) -> None:
    """The task is done: acknowledge and delete its entry and forget its record, so a
    duplicate report or a late reclaim finds nothing to count."""
    entry = task[b"entry"].decode()
    pipe.xack(keys.TASKS, keys.GROUP, entry)
    pipe.xdel(keys.TASKS, entry)
    pipe.hdel(keys.job_entries(job_id), entry)
    pipe.delete(keys.task(task_id))


def _write_progress(pipe, render: Render, pass_index: int, completed: list[int]) -> None:
    key = keys.render(render.job_id, render.name)
    pipe.hset(key, mapping={"err_sum": repr(render.err_sum), "err_unknown": render.err_unknown,
                            "passes_done": render.passes_done})
    if completed:
        pipe.hdel(key, *[f"done:{k}" for k in completed])
    if pass_index not in completed:
        pipe.hset(key, f"done:{pass_index}", render.done_in_pass[pass_index])


def _pass_done(pipe, s: Settings, job: Job, job_f: dict, render: Render, now: float) -> None:
    """A pass completed: a history point, the next passes the budget wants, or the end."""
    samples = render.schedule.units_after(render.passes_done)
    pipe.rpush(keys.history(job.id, render.name),
               json.dumps({"elapsed_s": render.elapsed(now), "rel_error": render.rel_error, "samples": samples}))
    p = plan(render.budget_kind, render.budget_value, render.schedule, render.progress(now), s.pass_window,
             max_units(render, s), MIN_UNITS_FOR_TARGET[render.integrator])
    apply_plan(pipe, job, render, p)
    events.add(pipe, job.id, "status")
    if p.finished:
        _render_done(pipe, s, job, job_f, render, now)


def _render_done(pipe, s: Settings, job: Job, job_f: dict, render: Render, now: float) -> None:
    """The render is done; the last render done makes the job done. Every commit
    watches the job hash and this writes it, so two renders ending at once cannot
    both miss being last."""
    pipe.hset(keys.render(job.id, render.name), mapping={
        "status": "done", "finished_at": repr(now), "achieved_time_s": repr(render.elapsed(now)),
        "achieved_rel_error": "" if render.rel_error is None else repr(render.rel_error)})
    renders_done = int(job_f.get(b"renders_done", b"0")) + 1
    pipe.hset(keys.job(job.id), "renders_done", renders_done)
    if renders_done == len(job.renders):
        control.mark_job_done(pipe, s, job)


def _count_metrics(pipe, res, pixels: int, now: float) -> None:
    pipe.hincrby(keys.METRICS, "tasks_done", 1)
    bucket = keys.tiles_rate(int(now // 10))
    pipe.incr(bucket)
    pipe.expire(bucket, 120)
    workers.record_tile(pipe, res.worker_id, pixels * res.count, res.stats.seconds)
