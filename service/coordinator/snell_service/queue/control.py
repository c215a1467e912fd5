"""Changes of a lease or a job outside the normal commit: heartbeat, hand-back,
failure and cancel. Each is one Lua script (lua.py), so none contends with
commits: cancel sets the job's final status, the flag every lease, heartbeat
and commit checks, and drops the job's queued tasks with their pass streams
and its leases in flight from their index, in O(renders + leases in flight)
whatever the job's size."""
from redis.asyncio import Redis

from ..core.config import Settings
from ..proto import queue_pb2
from . import keys, lua
from .commit import Denied
from .lease import Caller, worker_args
from .records import Render
from .status import JobStatus

MAX_HEARTBEAT_LEASES = 4096


async def heartbeat(r: Redis, s: Settings, caller: Caller, request: queue_pb2.HeartbeatRequest
                    ) -> list[queue_pb2.LeaseState]:
    """Move on the deadline of every lease the caller still holds; say which to stop and why."""
    args = []
    for ref in request.leases:
        try:
            task, secret = keys.parse_lease_id(ref.lease_id)
            args += [task.id, ref.attempt, keys.secret_hash(secret)]
        except ValueError:
            args += ["", ref.attempt, ""]
    rows = await lua.heartbeat(r, s, caller.key, *worker_args(caller, request.worker), len(request.leases), *args)
    return [queue_pb2.LeaseState(lease_id=ref.lease_id, keep_going=bool(keep), reason=reason.decode())
            for ref, (keep, reason) in zip(request.leases, rows)]


def _lease(lease_id: str) -> tuple[keys.TaskRef, str]:
    try:
        task, secret = keys.parse_lease_id(lease_id)
    except ValueError:
        raise Denied("not a lease id") from None
    return task, keys.secret_hash(secret)


def _check(state: bytes) -> bool:
    """True if the lease was the caller's current one; Denied if it never was."""
    state = state.decode() if isinstance(state, bytes) else state
    if state == "denied":
        raise Denied("this lease is not held by this worker")
    return state == "ok"


async def hand_back(r: Redis, s: Settings, caller: Caller, lease_id: str, attempt: int, costs_try: bool,
                    field: str = "", message: str = "") -> bool:
    """Make the lease claimable at once. A release (shutdown) is free; a transient
    failure costs a try, so a task that keeps failing ends its job (and its last
    message and field are what the job's error names)."""
    task, proof = _lease(lease_id)
    if field:
        field = worker_error_path(field, await render_of(r, task))
    return _check(await lua.hand_back(r, s, caller.key, task.id, attempt, proof, "0" if costs_try else "1",
                                      field, message[:2000],
                                      "tasks_failed_transient" if costs_try else "tasks_released"))


async def fail_task(r: Redis, s: Settings, caller: Caller, lease_id: str, attempt: int, field: str,
                    message: str) -> bool:
    """The renderer rejected the task's input: fail its job (only the caller's own task's)."""
    task, proof = _lease(lease_id)
    path = worker_error_path(field, await render_of(r, task))
    return _check(await lua.fail(r, s, caller.key, task.id, attempt, proof, path, message[:2000]))


async def render_of(r: Redis, task: keys.TaskRef) -> Render | None:
    fields = await r.hgetall(keys.render(task.job_id, task.render))
    return Render.from_redis(fields) if fields else None


async def fail_job(r: Redis, s: Settings, job_id: str, field: str, message: str) -> bool:
    return await end_job(r, s, job_id, JobStatus.FAILED, field, message)


async def cancel_job(r: Redis, s: Settings, job_id: str) -> bool:
    return await end_job(r, s, job_id, JobStatus.CANCELLED, "", "")


async def end_job(r: Redis, s: Settings, job_id: str, status: JobStatus, field: str, message: str) -> bool:
    """Fail or cancel: final status, queued and leased tasks dropped, an end event.
    False if the job is unknown or already final."""
    return bool(await lua.end_job(r, s, job_id, JobStatus(status).value, field, message))


def worker_error_path(field: str, render: Render | None) -> str:
    """A renderer field path made relative to the request body."""
    if not field:
        return ""
    if field.startswith("params") and render is not None:
        return f"renders[{render.index}].{field}"
    return f"scene.{field}"
