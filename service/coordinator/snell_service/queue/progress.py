"""A render's next step once a pass completed: the plan (schedule.py) decides which
passes to queue next or that the render is done, and lua.APPLY_PLAN applies it.

The commit script moves passes_done and marks the render in keys.REPLAN; the
coordinator that committed then plans at once. If it dies before it does, the
mark stays, and any coordinator's recovery loop (replan_due) plans it a moment
later, so no render stalls on a lost step. Applying is guarded by the
passes_done the plan was made for, so a plan is applied at most once."""
import json
import time
from dataclasses import replace

from redis.asyncio import Redis

from ..core.config import Settings
from . import keys, lua, workers
from .records import Render
from ..core.integrators import info
from .schedule import plan
from .store import builds_photon_maps, max_units, window

RATE_POINTS = 64  # history points a plan reads: bounded, and enough while passes grow (recent_rate)
REPLAN_AFTER_MS = 2000  # a mark this old was left by a coordinator that did not get to it
ATTEMPTS = 10


async def advance(r: Redis, s: Settings, job_id: str, name: str) -> None:
    for _ in range(ATTEMPTS):
        async with r.pipeline(transaction=False) as pipe:
            pipe.hgetall(keys.render(job_id, name))
            pipe.time()
            pipe.zcount(keys.WORKERS, workers.live_after(s, time.time()), "+inf")
            pipe.lrange(keys.history(job_id, name), -RATE_POINTS, -1)
            pipe.hget(keys.job(job_id), "created_at")
            fields, (sec, usec), live, points, created_at = await pipe.execute()
        if not fields:
            return
        render = Render.from_redis(fields)
        if render.planned == render.passes_done:
            return
        now = sec + usec / 1e6
        progress = render.progress(now)
        progress = replace(progress, rate=recent_rate(render, progress, points),
                           elapsed_s=since_accepted(now, created_at, progress.elapsed_s))
        p = plan(render.budget_kind, render.budget_value, render.schedule, progress,
                 window(render, s, live), max_units(render, s), info(render.integrator).min_units_for_target)
        rel = render.rel_error
        applied = await lua.apply_plan(
            r, s, job_id, name, render.passes_done, p.enqueue_until, "" if p.total is None else p.total,
            "1" if p.finished else "0", "" if rel is None else repr(rel),
            render.schedule.units_after(render.passes_done), "1" if builds_photon_maps(render) else "0",
            *(("", "") if p.tail is None else p.tail))
        if applied:
            return


def since_accepted(now: float, created_at: bytes | None, since_first_lease: float) -> float:
    """A time budget's clock: seconds since the job was accepted (its created_at),
    so that waiting for the first lease and the scene's fetch and build count, as
    the CLI's budget counts its start-up: a user's budget is the time to the
    result. created_at is the accepting coordinator's clock, `now` Redis's (hosts
    kept in step by NTP); never less than the time since the first lease."""
    if not created_at:
        return since_first_lease
    return max(since_first_lease, now - float(created_at))


def recent_rate(render: Render, p, points: list[bytes]) -> float | None:
    """Sample units per second over the recent passes that made the latter half of the
    units done: from the last history point with at most half of them to now, or None
    before a second pass has ended (the first carries the scene's fetch and build,
    which do not recur). Passes double, so that is the last pass, the largest so far,
    whose per-pass costs (lease, report batching, merge) weigh as little as they will
    in the next, and the most recent on a machine whose load moves; the rate over all
    passes since the first was low by the small passes' costs and ended renders
    16-22% early. Once passes stop growing (the cap) it spans several, which passes
    rendered side by side (one tile each) make necessary: one pass's own interval
    then measured up to 30x the rate."""
    done = render.schedule.units_after(render.passes_done)
    for raw in reversed(points):
        point = json.loads(raw)
        if 2 * point["samples"] <= done:
            units, seconds = done - point["samples"], p.elapsed_s - point["elapsed_s"]
            return units / seconds if units > 0 and seconds > 0 else None
    return None


async def replan_due(r: Redis, s: Settings, limit: int = 16) -> int:
    """Plan the renders whose mark is older than REPLAN_AFTER_MS; returns how many."""
    sec, usec = await r.time()
    due = await r.zrangebyscore(keys.REPLAN, "-inf", sec * 1000 + usec // 1000 - REPLAN_AFTER_MS, start=0, num=limit)
    for ref in due:
        job_id, name = keys.parse_render_ref(ref.decode())
        await advance(r, s, job_id, name)
    return len(due)
