"""The per-job event stream: tile updates and status changes, read by /events.

Tile events carry their data; status and end events carry only their kind, and
the reader attaches the job's current JobPublic, so a replay shows the truth."""
import json

from . import keys

MAXLEN = 200_000  # approximate trim: a reconnecting viewer needs recent events, not all


def add(pipe, job_id: str, kind: str, data: dict | None = None) -> None:
    """Queue one event on a pipeline (inside the transaction that caused it)."""
    pipe.xadd(keys.events(job_id), {"type": kind, "data": json.dumps(data or {})}, maxlen=MAXLEN, approximate=True)
