"""Putting passes of a render on the task stream."""
from . import keys
from .records import Job, Render
from .schedule import Plan

# Queues every tile of one pass. Lua because the per-job entry index and the task record
# need each entry's id, which XADD only returns after EXEC; it runs inside the
# caller's MULTI, so a pass is queued exactly when the transaction commits.
# (Task keys are computed from ARGV: fine on one Redis, not on Redis Cluster.)
ENQUEUE_PASS = """
local n = tonumber(ARGV[4])
for t = 0, n - 1 do
  local id = redis.call('XADD', KEYS[1], '*', 'job', ARGV[1], 'render', ARGV[2], 'pass', ARGV[3], 'tile', t)
  redis.call('HSET', KEYS[2], id, ARGV[5] .. t)
  redis.call('HSET', ARGV[6] .. t, 'entry', id, 'attempt', 1, 'tries', 0)
end
redis.call('HINCRBY', KEYS[3], 'tasks_enqueued', n)
return n
"""


def apply_plan(pipe, job: Job, render: Render, p: Plan) -> None:
    """Queue the passes a plan wants (and record a time budget's final sample count)."""
    if p.total is not None and render.total_units is None:
        render.total_units = p.total
        pipe.hset(keys.render(job.id, render.name), "total_units", p.total)
    queue_passes(pipe, job, render, p.enqueue_until)


def queue_passes(pipe, job: Job, render: Render, until: int) -> None:
    """Queue passes render.enqueued..until-1, pass by pass, on a pipeline in MULTI."""
    for k in range(render.enqueued, until):
        pipe.eval(ENQUEUE_PASS, 3, keys.TASKS, keys.job_entries(job.id), keys.METRICS,
                  job.id, render.name, k, job.tiles, keys.task_id(job.id, render.name, k, ""),
                  keys.task_prefix(job.id, render.name, k))
    if until > render.enqueued:
        pipe.hset(keys.render(job.id, render.name), "enqueued", until)
        render.enqueued = until
