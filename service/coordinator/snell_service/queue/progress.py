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

REPLAN_AFTER_MS = 2000  # a mark this old was left by a coordinator that did not get to it
ATTEMPTS = 10


async def advance(r: Redis, s: Settings, job_id: str, name: str) -> None:
    for _ in range(ATTEMPTS):
        async with r.pipeline(transaction=False) as pipe:
            pipe.hgetall(keys.render(job_id, name))
            pipe.time()
            pipe.zcount(keys.WORKERS, workers.live_after(s, time.time()), "+inf")
            pipe.lindex(keys.history(job_id, name), 0)
            fields, (sec, usec), live, first_point = await pipe.execute()
        if not fields:
            return
        render = Render.from_redis(fields)
        if render.planned == render.passes_done:
            return
        now = sec + usec / 1e6
        progress = render.progress(now)
        progress = replace(progress, rate=rate_after_first_pass(render, progress, first_point))
        p = plan(render.budget_kind, render.budget_value, render.schedule, progress,
                 window(render, s, live), max_units(render, s), info(render.integrator).min_units_for_target)
        rel = render.rel_error
        applied = await lua.apply_plan(
            r, s, job_id, name, render.passes_done, p.enqueue_until, "" if p.total is None else p.total,
            "1" if p.finished else "0", "" if rel is None else repr(rel),
            render.schedule.units_after(render.passes_done), "1" if builds_photon_maps(render) else "0")
        if applied:
            return


def rate_after_first_pass(render: Render, p, first_point: bytes | None) -> float | None:
    """Sample units per second since the first pass ended (its history point), or None
    before a later pass has ended: a time budget's plan then sees the steady rate."""
    if not first_point:
        return None
    point = json.loads(first_point)
    units = render.schedule.units_after(render.passes_done) - point["samples"]
    seconds = p.elapsed_s - point["elapsed_s"]
    return units / seconds if units > 0 and seconds > 0 else None


async def replan_due(r: Redis, s: Settings, limit: int = 16) -> int:
    """Plan the renders whose mark is older than REPLAN_AFTER_MS; returns how many."""
    sec, usec = await r.time()
    due = await r.zrangebyscore(keys.REPLAN, "-inf", sec * 1000 + usec // 1000 - REPLAN_AFTER_MS, start=0, num=limit)
    for ref in due:
        job_id, name = keys.parse_render_ref(ref.decode())
        await advance(r, s, job_id, name)
    return len(due)
