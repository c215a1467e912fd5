"""Reading a submission: a JSON body, or multipart with a `job` part and mesh files,
never more than the configured upload limit (413, field "upload")."""
from typing import Any

from starlette.datastructures import UploadFile
from starlette.requests import Request

from ..errors import InputError
from ..job_request import loads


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


def is_multipart(request: Request) -> bool:
    return request.headers.get("content-type", "").startswith("multipart/form-data")


async def read_form(request: Request, body: bytes):
    """Parse multipart form data from an already read (and size-checked) body."""
    async def replay():
        return {"type": "http.request", "body": body, "more_body": False}
    return await Request(request.scope, replay).form(max_files=10_000, max_fields=100, max_part_size=len(body) + 1)


async def read_submission(request: Request, limit: int) -> tuple[Any, dict[str, bytes]]:
    """The job as parsed JSON, and the uploaded files by name."""
    body = await read_limited(request, limit)
    if not is_multipart(request):
        return loads(body, "scene"), {}
    form = await read_form(request, body)
    job, uploads = None, {}
    for name, part in form.multi_items():
        if name == "job":  # as a plain field or as a file
            job = loads(await part.read() if isinstance(part, UploadFile) else part, "scene")
        elif isinstance(part, UploadFile):
            if part.filename in uploads:
                raise InputError("upload", f"file {part.filename!r} uploaded twice")
            uploads[part.filename] = await part.read()
    if job is None:
        raise InputError("job", "multipart submission needs a `job` part holding the job JSON")
    return job, uploads


async def read_blob(request: Request, limit: int) -> bytes:
    """A blob upload: the raw body, or the first file of a multipart form."""
    body = await read_limited(request, limit)
    if not is_multipart(request):
        return body
    form = await read_form(request, body)
    for _name, part in form.multi_items():
        if isinstance(part, UploadFile):
            return await part.read()
    raise InputError("file", "no file part in the upload")
