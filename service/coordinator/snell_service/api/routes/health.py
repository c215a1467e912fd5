"""Liveness (with Redis) and Prometheus metrics."""
from typing import Any

from fastapi import APIRouter
from fastapi.responses import JSONResponse, PlainTextResponse

from ...queue import metrics
from ..deps import RedisDep, SettingsDep

router = APIRouter(tags=["health"])


@router.get("/healthz")
async def healthz(*, r: RedisDep) -> Any:
    """200 when Redis answers, 503 when it does not."""
    try:
        await r.ping()
    except Exception as e:  # any failure to reach Redis is "unhealthy", whatever its type
        return JSONResponse({"status": "unhealthy", "redis": str(e)}, status_code=503)
    return {"status": "ok", "redis": "ok"}


@router.get("/metrics", response_class=PlainTextResponse)
async def prometheus_metrics(*, r: RedisDep, settings: SettingsDep) -> PlainTextResponse:
    """Tasks queued / leased / done / reclaimed / stale-dropped, jobs by status, tiles/s, workers."""
    text = metrics.prometheus(await metrics.snapshot(r, settings.lease_timeout_s))
    return PlainTextResponse(text, media_type="text/plain; version=0.0.4")
