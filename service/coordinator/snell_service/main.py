"""The coordinator: FastAPI and the grpc.aio TileQueue server in one asyncio loop."""
import argparse
import asyncio
from contextlib import asynccontextmanager

import uvicorn
from fastapi import FastAPI
from fastapi.staticfiles import StaticFiles
from redis.asyncio import Redis

from .api import errors
from .api.main import api_router
from .api.openapi import add_job_schema
from .api.routes import health
from .core.config import Settings
from .grpc_server import create_server
from .queue.store import ensure_group


@asynccontextmanager
async def lifespan(app: FastAPI):
    """Start the gRPC server beside uvicorn and stop it first on shutdown."""
    await ensure_group(app.state.redis)
    grpc_server = create_server(app.state.settings)  # with Redis clients of its own (core/redis.py)
    await grpc_server.start()
    yield
    await grpc_server.stop(grace=1.0)
    await app.state.redis.aclose()


def create_app(settings: Settings) -> FastAPI:
    app = FastAPI(title="Snell", summary="distributed render service", version="0.1.0", lifespan=lifespan)
    app.state.settings = settings
    app.state.redis = Redis.from_url(settings.redis_url)
    errors.install(app)
    app.include_router(api_router, prefix="/api/v1")
    app.include_router(health.router)
    add_job_schema(app)
    if settings.web_dir.is_dir():  # last, so the API routes win
        app.mount("/", StaticFiles(directory=settings.web_dir, html=True), name="web")
    return app


def parse_settings(argv: list[str] | None = None) -> Settings:
    """Settings from SNELL_* variables, each overridable by --field-name."""
    parser = argparse.ArgumentParser(prog="snell-coordinator", description=__doc__)
    for name, field in Settings.model_fields.items():
        parser.add_argument(f"--{name.replace('_', '-')}", dest=name, help=f"default {field.default}")
    args = vars(parser.parse_args(argv))
    return Settings(**{k: v for k, v in args.items() if v is not None})


def run() -> None:
    settings = parse_settings()
    config = uvicorn.Config(create_app(settings), host=settings.http_host, port=settings.http_port,
                            log_level=settings.log_level, timeout_graceful_shutdown=2)
    asyncio.run(uvicorn.Server(config).serve())
