"""Reading a submission: a JSON body, or multipart with a `job` part and mesh files,
never more than the configured upload limit (413, field "upload").

The body is read on the event loop (it arrives in chunks); splitting and parsing
it are plain functions of its bytes, so that a big one can run in another
process (offload.py)."""
from typing import Any

from python_multipart.exceptions import FormParserError
from python_multipart.multipart import MultipartParser, parse_options_header
from starlette.requests import Request

from ..core.config import Settings
from ..errors import InputError
from ..job_request import JobSpec, loads, parse_job

MAX_PARTS = 10_000


async def read_limited(request: Request, limit: int) -> bytes:
    """The request body, refused as soon as it is over `limit` bytes."""
    declared = request.headers.get("content-length")
    if declared and declared.isdigit() and int(declared) > limit:
        raise InputError("upload", f"{declared} bytes is over the upload limit of {limit} bytes", 413)
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise InputError("upload", f"over the upload limit of {limit} bytes", 413)
        chunks.append(chunk)
    return b"".join(chunks)


def media_type(content_type: str) -> str:
    return content_type.split(";", 1)[0].strip().lower()


def is_multipart(content_type: str) -> bool:
    return media_type(content_type) == "multipart/form-data"


def split_multipart(content_type: str, body: bytes) -> list[tuple[str, str | None, bytes]]:
    """The parts of a multipart/form-data body: (field name, file name or None, content)."""
    _, options = parse_options_header(content_type)
    boundary = options.get(b"boundary")
    if not boundary:
        raise InputError("upload", "multipart/form-data without a boundary")
    parts: list[tuple[str, str | None, bytes]] = []
    headers: dict[bytes, bytes] = {}
    state = {"field": b"", "value": b"", "data": []}

    def on_header_end():
        headers[state["field"].lower()] = state["value"]
        state["field"], state["value"] = b"", b""

    def on_part_end():
        if len(parts) >= MAX_PARTS:
            raise InputError("upload", f"more than {MAX_PARTS} parts")
        _, disposition = parse_options_header(headers.get(b"content-disposition", b""))
        filename = disposition.get(b"filename")
        parts.append((disposition.get(b"name", b"").decode("utf-8", "replace"),
                      filename.decode("utf-8", "replace") if filename is not None else None,
                      b"".join(state["data"])))
        headers.clear()
        state["data"] = []

    parser = MultipartParser(boundary, {
        "on_header_field": lambda d, a, b: state.update(field=state["field"] + d[a:b]),
        "on_header_value": lambda d, a, b: state.update(value=state["value"] + d[a:b]),
        "on_header_end": on_header_end,
        "on_part_data": lambda d, a, b: state["data"].append(d[a:b]),
        "on_part_end": on_part_end,
    })
    try:
        parser.write(body)
        parser.finalize()
    except FormParserError as e:
        raise InputError("upload", f"malformed multipart body: {e}") from None
    return parts


def read_submission(content_type: str, body: bytes, max_depth: int) -> tuple[Any, dict[str, bytes]]:
    """The job as parsed JSON, and the uploaded files by name."""
    if not is_multipart(content_type):
        return loads(body, "", max_depth), {}
    job, uploads = None, {}
    for name, filename, content in split_multipart(content_type, body):
        if name == "job":  # as a plain field or as a file
            job = loads(content, "job", max_depth)
        elif filename is not None:
            if filename in uploads:
                raise InputError("upload", f"file {filename!r} uploaded twice")
            uploads[filename] = content
    if job is None:
        raise InputError("job", "multipart submission needs a `job` part holding the job JSON")
    return job, uploads


def submission_spec(content_type: str, body: bytes, settings: Settings) -> JobSpec:
    """A submission's bytes to a checked JobSpec: everything that is proportional to its size."""
    job, uploads = read_submission(content_type, body, settings.max_json_depth)
    return parse_job(job, uploads, settings)


def blob_content(content_type: str, body: bytes) -> bytes:
    """A blob upload: the raw body, or the first file of a multipart form."""
    if not is_multipart(content_type):
        return body
    for _name, filename, content in split_multipart(content_type, body):
        if filename is not None:
            return content
    raise InputError("file", "no file part in the upload")
