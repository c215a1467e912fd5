"""Server-sent events of a job, read from its Redis stream, so any coordinator serves them."""
import json
from typing import Annotated, AsyncIterator

from fastapi import APIRouter, Header
from fastapi.responses import StreamingResponse
from redis.asyncio import Redis

from ...queue import keys, store
from ...schemas import ErrorPublic
from ...views import job_public
from ..deps import JobDep, RedisDep

router = APIRouter(prefix="/jobs/{job_id}", tags=["events"])

BLOCK_MS = 10_000  # a comment line this often keeps proxies from closing an idle stream


@router.get("/events", response_class=StreamingResponse, responses={
    200: {"content": {"text/event-stream": {}}, "description":
          "event `tile` {render, index, x, y, width, height, pass, samples, elapsed_s, rel_error}; "
          "event `status` and `end` with the JobPublic; ids are stream ids (Last-Event-ID resumes)"},
    404: {"model": ErrorPublic}})
async def job_events(*, r: RedisDep, job: JobDep,
                     last_event_id: Annotated[str | None, Header()] = None) -> StreamingResponse:
    """Tile updates and status changes as they happen, from Last-Event-ID on (default: the start)."""
    return StreamingResponse(stream(r, job.id, last_event_id or "0-0"), media_type="text/event-stream",
                             headers={"Cache-Control": "no-store", "X-Accel-Buffering": "no"})


async def stream(r: Redis, job_id: str, last_id: str) -> AsyncIterator[str]:
    while True:
        reply = await r.xread({keys.events(job_id): last_id}, count=500, block=BLOCK_MS)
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


async def status_data(r: Redis, job_id: str) -> str:
    job = await store.load_job(r, job_id)
    return json.dumps(job_public(job, await store.load_renders(r, job)) if job else {})
