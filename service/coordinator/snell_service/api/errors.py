"""Every error body is {"detail": {"field": "<path>", "message": "<text>"}}, 5xx included.

- 401 carries `WWW-Authenticate: Bearer`; 429 and 503 carry `Retry-After`.
- Redis out of reach (down, restarting, partitioned) is a 503: the request may be
  retried, and nothing it did was half-done (every write is one MULTI or script).
- Redis pools all busy past their wait (core/redis.py) is a 429: load, not a fault.
"""
import asyncio
import logging
import re

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from redis.exceptions import ConnectionError as RedisConnectionError, RedisError
from starlette.exceptions import HTTPException

from ..errors import InputError
from ..job_request import loc_path
from ..limits import TooMany

log = logging.getLogger("snell.api")


def error_response(status: int, field: str, message: str, headers: dict | None = None) -> JSONResponse:
    return JSONResponse({"detail": {"field": field, "message": message}}, status_code=status, headers=headers)


def retry_after(request: Request) -> dict:
    return {"Retry-After": str(request.app.state.settings.redis_retry_after_s)}


async def input_error(request: Request, exc: InputError) -> JSONResponse:
    headers = {}
    if isinstance(exc, TooMany):
        headers["Retry-After"] = str(exc.retry_after_s)
    elif exc.status_code == 503:
        headers = retry_after(request)
    elif exc.status_code == 401:
        headers["WWW-Authenticate"] = "Bearer"
    return error_response(exc.status_code, exc.field, exc.message, headers)


def pool_exhausted(exc: RedisError) -> bool:
    """BlockingConnectionPool's "no connection became free in time" (redis-py raises it
    as a ConnectionError from an asyncio timeout)."""
    return isinstance(exc, RedisConnectionError) and isinstance(exc.__cause__, asyncio.TimeoutError)


async def redis_error(request: Request, exc: RedisError) -> JSONResponse:
    if pool_exhausted(exc):
        return error_response(429, "", "the coordinator is at its limit of Redis connections; try again shortly",
                              {"Retry-After": "1"})
    log.warning("Redis unavailable for %s %s: %s", request.method, request.url.path, exc)
    return error_response(503, "", f"the job store (Redis) is unavailable: {exc}", retry_after(request))


async def validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
    err = exc.errors()[0]
    return error_response(422, loc_path(err["loc"]), err["msg"])


async def http_error(request: Request, exc: HTTPException) -> JSONResponse:
    detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
    headers = dict(getattr(exc, "headers", None) or {})
    if exc.status_code == 405:  # Starlette names the methods of one route; a path may have several
        headers["Allow"] = ", ".join(allowed_methods(request))
    return error_response(exc.status_code, "", detail, headers)


def allowed_methods(request: Request) -> list[str]:
    """The methods the OpenAPI document gives the request's path."""
    methods = set()
    for template, ops in request.app.openapi()["paths"].items():
        if re.fullmatch(re.sub(r"\\{[^}]+\\}", "[^/]+", re.escape(template)), request.url.path):
            methods |= {m.upper() for m in ops}
    return sorted(methods)


async def unexpected_error(request: Request, exc: Exception) -> JSONResponse:
    log.exception("unexpected error in %s %s", request.method, request.url.path)
    return error_response(500, "", f"internal error ({type(exc).__name__}); it has been logged")


def install(app: FastAPI) -> None:
    app.add_exception_handler(InputError, input_error)
    app.add_exception_handler(RedisError, redis_error)
    app.add_exception_handler(RequestValidationError, validation_error)
    app.add_exception_handler(HTTPException, http_error)
    app.add_exception_handler(Exception, unexpected_error)
