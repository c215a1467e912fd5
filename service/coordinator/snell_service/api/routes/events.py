"""Server-sent events of a job, read from its Redis stream, so any coordinator serves them."""
import json
import logging
import re
from typing import Annotated, AsyncIterator

from fastapi import APIRouter, Header
from fastapi.responses import StreamingResponse
from redis.asyncio import Redis
from redis.exceptions import RedisError

from ...core.config import Settings
from ...errors import InputError
from ...queue import keys, store
from ...schemas import ErrorPublic
from ...views import job_public
from ..deps import BlockingRedisDep, JobDep, RedisDep, SettingsDep

router = APIRouter(prefix="/jobs/{job_id}", tags=["events"])
log = logging.getLogger("snell.events")

STREAM_ID = re.compile(r"^(\d{1,20})-(\d{1,20})$")


def last_event_id(value: str | None) -> str:
    """A Redis stream id ("<ms>-<seq>", both uint64) from the Last-Event-ID header; 400 otherwise."""
    if value is None or value == "":
        return "0-0"
    m = STREAM_ID.match(value)
    if not m or max(int(m[1]), int(m[2])) >= 2**64:
        raise InputError("Last-Event-ID", f"{value[:40]!r} is not an event id of this stream (<ms>-<seq>)", 400)
    return value


@router.get("/events", response_class=StreamingResponse, responses={
    200: {"content": {"text/event-stream": {}}, "description":
          "event `tile` {render, index, x, y, width, height, pass, samples, elapsed_s, rel_error, rel_error_interval}; "
          "event `status` and `end` with the JobPublic; ids are stream ids (Last-Event-ID resumes); "
          "a comment line at least every sse_keepalive_s while nothing happens"},
    400: {"model": ErrorPublic}, 404: {"model": ErrorPublic}})
async def job_events(*, r: RedisDep, blocking: BlockingRedisDep, settings: SettingsDep, job: JobDep,
                     last_event: Annotated[str | None, Header(alias="Last-Event-ID")] = None) -> StreamingResponse:
    """Tile updates and status changes as they happen, from Last-Event-ID on (default: the start)."""
    start = last_event_id(last_event)
    return StreamingResponse(stream(r, blocking, settings, job.id, start), media_type="text/event-stream",
                             headers={"Cache-Control": "no-store", "X-Accel-Buffering": "no"})


async def stream(r: Redis, blocking: Redis, settings: Settings, job_id: str, last_id: str) -> AsyncIterator[str]:
    """Blocking reads of the job's stream, each at most one keep-alive period long. If
    Redis goes away the stream ends, and the client resumes from its last id."""
    block_ms = max(1, int(min(settings.sse_keepalive_s * 1000, settings.redis_block_max_ms)))
    try:
        while True:
            reply = await blocking.xread({keys.events(job_id): last_id}, count=500, block=block_ms)
            if not reply:
                yield ": keep-alive\n\n"
                continue
            for entry_id, fields in reply[0][1]:
                last_id = entry_id.decode()
                kind = fields[b"type"].decode()
                data = fields[b"data"].decode() if kind == "tile" else await status_data(r, job_id)
                yield f"id: {last_id}\nevent: {kind}\ndata: {data}\n\n"
                if kind == "end":
                    return
    except RedisError as e:
        log.warning("event stream of job %s ends, Redis is unavailable: %s", job_id, e)
        yield ": the job store is unavailable; reconnect with Last-Event-ID\n\n"


async def status_data(r: Redis, job_id: str) -> str:
    job = await store.load_job(r, job_id)
    return json.dumps(job_public(job, await store.load_renders(r, job)) if job else {})
