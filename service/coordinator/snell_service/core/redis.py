"""Redis clients that fit their use, built from Settings in one place.

Each purpose gets a pool of its own, so a burst of one kind of work (100 event
streams, a storm of leases) cannot take the connections another needs:
- "http": request handlers; short commands.
- "grpc": the TileQueue handlers; short commands and Lua scripts.
- "blocking": commands that block in Redis (XREAD BLOCK for event streams,
  XREADGROUP BLOCK for leases); one connection each while they wait.

The pools block when full (for at most `redis_pool_timeout_s`) instead of
failing at once, so load waits or, past that, gets a 429/503 from the API
rather than a 500. The socket timeout is longer than any blocking read the
service makes (`redis_block_max_ms`), so a quiet stream is never cut. The URL
carries AUTH/ACL credentials (redis://user:password@host) and TLS (rediss://).
"""
from redis.asyncio import BlockingConnectionPool, Redis
from redis.asyncio.retry import Retry
from redis.backoff import ExponentialWithJitterBackoff
from redis.exceptions import ConnectionError, TimeoutError

from .config import Settings

PURPOSES = ("http", "grpc", "blocking")


def pool_size(settings: Settings, purpose: str) -> int:
    return {"http": settings.redis_pool_http, "grpc": settings.redis_pool_grpc,
            "blocking": settings.redis_pool_blocking}[purpose]


def connect(settings: Settings, purpose: str) -> Redis:
    """A client for one purpose, with its own blocking pool."""
    if purpose not in PURPOSES:
        raise ValueError(f"unknown Redis purpose {purpose!r}")
    tls = {"ssl_ca_certs": str(settings.redis_tls_ca_file)} if settings.redis_tls_ca_file else {}
    pool = BlockingConnectionPool.from_url(
        settings.redis_url, **tls, max_connections=pool_size(settings, purpose), timeout=settings.redis_pool_timeout_s,
        socket_timeout=settings.redis_block_max_ms / 1000 + settings.redis_socket_timeout_s,
        socket_connect_timeout=settings.redis_socket_timeout_s, health_check_interval=30,
        retry=Retry(ExponentialWithJitterBackoff(base=0.05, cap=1.0), retries=3),
        retry_on_error=[ConnectionError, TimeoutError])
    return Redis(connection_pool=pool)
