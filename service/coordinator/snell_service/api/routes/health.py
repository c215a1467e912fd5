"""Liveness (with Redis) and Prometheus metrics."""
from typing import Any

from fastapi import APIRouter
from fastapi.responses import JSONResponse, PlainTextResponse
from redis.exceptions import RedisError

from ...queue import metrics
from ..deps import AdminDep, OffloadDep, RedisDep, SettingsDep
from ..errors import pool_exhausted

router = APIRouter(tags=["health"])
UNHEALTHY = {503: {"description": "Redis does not answer (see Retry-After)"}}
# Spelled out: a `model` here would be documented as the route's text/plain.
ERROR_JSON = {"application/json": {"schema": {"$ref": "#/components/schemas/ErrorPublic"}}}
ADMIN_ONLY = {status: {"description": "see ErrorPublic", "content": ERROR_JSON} for status in (401, 403, 429, 503)}


@router.get("/healthz", responses=UNHEALTHY)
async def healthz(*, r: RedisDep, settings: SettingsDep, offload: OffloadDep) -> Any:
    """200 when Redis answers, 503 (with Retry-After) when it does not. No token needed (probes).
    Every connection busy with other requests is load, not a fault: 200, "busy".
    "parsers" says whether the parsing processes have finished starting ("ready") or
    not ("starting"): a coordinator serves meanwhile, but its start-up still takes
    CPU, which a benchmark on shared cores waits out."""
    try:
        await r.ping()
    except (RedisError, OSError) as e:  # any other failure to reach Redis is "unhealthy"
        if isinstance(e, RedisError) and pool_exhausted(e):
            return {"status": "ok", "redis": "busy", "parsers": _parsers(offload)}
        return JSONResponse({"status": "unhealthy", "redis": str(e)}, status_code=503,
                            headers={"Retry-After": str(settings.redis_retry_after_s)})
    return {"status": "ok", "redis": "ok", "parsers": _parsers(offload)}


def _parsers(offload) -> str:
    return "ready" if offload.ready() else "starting"


@router.get("/metrics", response_class=PlainTextResponse, responses=ADMIN_ONLY)
async def prometheus_metrics(*, r: RedisDep, settings: SettingsDep, _admin: AdminDep) -> PlainTextResponse:
    """Tasks queued / leased / done / reclaimed / stale-dropped, jobs by status, tiles/s, workers (admins only)."""
    text = metrics.prometheus(await metrics.snapshot(r, settings.lease_timeout_s))
    return PlainTextResponse(text, media_type="text/plain; version=0.0.4")
