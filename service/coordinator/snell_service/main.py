"""The coordinator: FastAPI and the grpc.aio TileQueue server in one asyncio loop."""
import argparse
import asyncio
import logging
import signal
import sys
import typing
from contextlib import asynccontextmanager

import uvicorn
from fastapi import FastAPI
from fastapi.staticfiles import StaticFiles
from starlette.routing import Match, Mount
from redis.exceptions import RedisError

from .api import errors
from .api.main import api_router
from .api.openapi import add_job_schema
from .api.routes import health
from .api.security import SecurityMiddleware
from .core.auth import TokenSource
from .core.config import Settings, is_loopback
from .core.redis import connect
from .grpc_server import create_server
from .offload import Offload
from .queue.store import ensure_group

log = logging.getLogger("snell.coordinator")
GROUP_RETRY_MAX_S = 5.0


async def ensure_group_when_reachable(r) -> None:
    """The consumer group, created as soon as Redis answers (backing off until then)."""
    delay = 0.1
    while True:
        try:
            return await ensure_group(r)
        except (RedisError, OSError) as e:
            log.warning("Redis not reachable yet (%s); retrying in %.1f s", e, delay)
            await asyncio.sleep(delay)
            delay = min(2 * delay, GROUP_RETRY_MAX_S)


@asynccontextmanager
async def lifespan(app: FastAPI):
    """Start the gRPC server beside uvicorn and stop it first on shutdown. The
    coordinator starts while Redis is down too: it answers 503 until Redis is back."""
    state = app.state
    state.offload.start()
    group = asyncio.create_task(ensure_group_when_reachable(state.redis_http))
    await asyncio.wait([group], timeout=2.0)
    grpc_server = create_server(state.settings, state.tokens)  # with Redis clients of its own (core/redis.py)
    await grpc_server.start()
    yield
    await grpc_server.stop(grace=1.0)
    group.cancel()
    state.offload.close()
    for client in (state.redis_http, state.redis_blocking):
        await client.aclose()


def create_app(settings: Settings) -> FastAPI:
    """The app; its state holds the settings, the tokens, one Redis client per purpose
    (core/redis.py: redis_http for handlers, redis_blocking for event streams; the
    TileQueue server makes its own) and the offload pools."""
    app = FastAPI(title="Snell", summary="distributed render service", version="0.1.0", lifespan=lifespan)
    app.state.settings = settings
    app.state.tokens = TokenSource(settings.tokens_file, settings.tokens)
    app.state.redis_http = connect(settings, "http")
    app.state.redis_blocking = connect(settings, "blocking")
    app.state.offload = Offload(settings)
    errors.install(app)
    app.add_middleware(SecurityMiddleware, cors_origins=settings.cors_origins, tokens=app.state.tokens,
                       insecure=settings.insecure)
    app.include_router(api_router, prefix="/api/v1")
    app.include_router(health.router)
    add_job_schema(app)
    if settings.web_dir.is_dir():  # last, so the API routes win
        app.router.routes.append(WebMount("/", StaticFiles(directory=settings.web_dir, html=True), name="web"))
    return app


class WebMount(Mount):
    """The viewer's files at /, but never in the API's paths: a wrong method there is
    the API's 405, and an unknown API path its JSON 404."""
    API_PATHS = ("/api/", "/healthz", "/metrics", "/openapi.json", "/docs", "/redoc")

    def matches(self, scope):
        if scope.get("path", "").startswith(self.API_PATHS):
            return Match.NONE, {}
        return super().matches(scope)


def binding_refusal(settings: Settings, tokens: TokenSource) -> str | None:
    """Why the coordinator must not start with these binds, or None. Anything beyond
    loopback needs authentication: API and worker tokens (or, for gRPC, client
    certificates), unless the operator says --insecure."""
    if settings.insecure:
        return None
    has_tokens = tokens.current().configured
    open_binds = [f"{what} {host}" for what, host, authed in (
        ("HTTP", settings.http_host, has_tokens),
        ("gRPC", settings.grpc_host, has_tokens or settings.grpc_client_ca_file is not None))
        if not authed and not is_loopback(host)]
    if not open_binds:
        return None
    return (f"refusing to bind {' and '.join(open_binds)} without authentication: anyone who can reach it could "
            "submit, read and cancel jobs, or pose as a worker. Give tokens (--tokens-file, made with "
            "`snell-token create`), or pass --insecure to accept the risk.")


def _is_list(annotation) -> bool:
    return typing.get_origin(annotation) is list


def _is_bool(annotation) -> bool:
    return annotation is bool


def parse_settings(argv: list[str] | None = None) -> Settings:
    """Settings from SNELL_* variables, each overridable by --field-name
    (booleans as --name / --no-name, lists by repeating the flag)."""
    parser = argparse.ArgumentParser(prog="snell-coordinator", description=__doc__)
    for name, field in Settings.model_fields.items():
        flag, kw = f"--{name.replace('_', '-')}", {"dest": name, "help": f"default {field.default}", "default": None}
        if _is_bool(field.annotation):
            kw["action"] = argparse.BooleanOptionalAction
        elif _is_list(field.annotation):
            kw["action"] = "append"
        parser.add_argument(flag, **kw)
    args = vars(parser.parse_args(argv))
    return Settings(**{k: v for k, v in args.items() if v is not None})


STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT)


def exit_after_shutdown(signum: int, frame) -> None:
    """The stop signals' handler outside uvicorn's serve(). uvicorn shuts down on them,
    then raises the signal again with the handler that was there before it: with the
    default one the process died by the signal, so atexit never ran, multiprocessing's
    finalizers left the parsing pool's named semaphores to its resource tracker, and
    every stop logged "leaked semaphore objects". A stop asked for is a clean exit."""
    raise SystemExit(0)


def run() -> None:
    settings = parse_settings()
    logging.basicConfig(level=settings.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        app = create_app(settings)
    except (OSError, ValueError) as e:  # the tokens file is missing or malformed
        print(f"snell-coordinator: cannot read the tokens: {e}", file=sys.stderr)
        sys.exit(2)
    refusal = binding_refusal(settings, app.state.tokens)
    if refusal:
        print(f"snell-coordinator: {refusal}", file=sys.stderr)
        sys.exit(2)
    if not app.state.tokens.current().configured:
        log.warning("no tokens configured: every caller on loopback is an admin")
    tls = {}
    if settings.tls_cert_file or settings.tls_key_file:
        if not (settings.tls_cert_file and settings.tls_key_file):
            print("snell-coordinator: --tls-cert-file and --tls-key-file go together", file=sys.stderr)
            sys.exit(2)
        tls = {"ssl_certfile": str(settings.tls_cert_file), "ssl_keyfile": str(settings.tls_key_file)}
    config = uvicorn.Config(app, host=settings.http_host, port=settings.http_port, log_level=settings.log_level,
                            timeout_graceful_shutdown=2, **tls)
    for stop in STOP_SIGNALS:
        signal.signal(stop, exit_after_shutdown)
    asyncio.run(uvicorn.Server(config).serve())

