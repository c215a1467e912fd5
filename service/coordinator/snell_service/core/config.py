"""The coordinator's one settings object: environment (SNELL_*) and snell-coordinator flags."""
import ipaddress
from pathlib import Path

from pydantic_settings import BaseSettings, SettingsConfigDict

# service/coordinator/snell_service/core/config.py -> the repository root
REPO = Path(__file__).resolve().parents[4]


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="SNELL_")

    # redis://[user:password@]host:port/db, or rediss:// for TLS (core/redis.py).
    # Give a password through SNELL_REDIS_URL (e.g. from a Secret), not a flag,
    # which other users of the machine can read in the process list.
    redis_url: str = "redis://127.0.0.1:6379/0"
    # The CA that signed Redis's certificate, for rediss:// (default: the system's).
    redis_tls_ca_file: Path | None = None
    # Connections per purpose (core/redis.py); a full pool waits this long, then the call fails.
    redis_pool_http: int = 64
    redis_pool_grpc: int = 64
    redis_pool_blocking: int = 256
    redis_pool_timeout_s: float = 5.0
    # Socket timeout beyond the longest blocking read (redis_block_max_ms).
    redis_socket_timeout_s: float = 5.0
    redis_block_max_ms: int = 10_000
    http_host: str = "127.0.0.1"
    http_port: int = 8080
    grpc_host: str = "127.0.0.1"
    grpc_port: int = 50051
    log_level: str = "info"

    # Who may call (core/auth.py): a tokens file and/or the same JSON inline.
    # Without any token, only loopback binds are allowed, unless `insecure`.
    tokens_file: Path | None = None
    tokens: str = ""
    insecure: bool = False
    # TLS for HTTP and gRPC: certificate chain and key (PEM). With
    # grpc_client_ca_file, workers must also present a client certificate (mTLS).
    tls_cert_file: Path | None = None
    tls_key_file: Path | None = None
    grpc_client_ca_file: Path | None = None
    # Browser origins (scheme://host:port) allowed to call the API besides the
    # coordinator's own; any other Origin is refused (403) before a handler runs.
    cors_origins: list[str] = []

    # Per principal, counted in Redis so that every coordinator agrees. Past a
    # limit the answer is 429 with Retry-After. 0 turns a limit off.
    rate_limit_rps: float = 200.0        # sustained requests per second
    rate_limit_burst: int = 400          # requests allowed at once above the sustained rate
    quota_jobs: int = 16                 # jobs queued or running at once
    quota_work: float = 64 * 4096 * 4096  # pixels x samples of those jobs
    # What an open-ended render (time_budget_s, target_rel_error) counts per pixel.
    quota_open_samples: int = 1024
    quota_retry_after_s: int = 10

    # Work proportional to input size runs off the event loop: a request body
    # over offload_bytes is parsed and validated in one of parse_processes
    # processes; EXR encoding runs on at most encode_threads threads. At most
    # offload_queue requests wait for either; more get a 429.
    offload_bytes: int = 256 * 1024
    parse_processes: int = 2
    encode_threads: int = 2
    offload_queue: int = 32
    # Event streams send a comment at least this often while a job is quiet.
    sse_keepalive_s: float = 10.0
    # How long clients are told to wait (Retry-After) while Redis is unreachable.
    redis_retry_after_s: int = 2

    # A lease not heartbeated for this long is reclaimed and handed to another worker.
    lease_timeout_s: float = 10.0
    # Workers heartbeat this often; a few heartbeats fit in one lease timeout.
    heartbeat_ms: int = 2000
    # A task whose lease was lost (or failed transiently) this many times fails its job.
    max_tries: int = 5
    # Upper bound of Lease's blocking wait, whatever the worker asks.
    lease_wait_max_ms: int = 5000
    # Most tasks one Lease hands out (a worker asks for max_tasks; this caps it).
    lease_batch_max: int = 16

    # Input limits: anything above is a 4xx naming the field.
    max_width: int = 8192
    max_height: int = 8192
    max_pixels: int = 4096 * 4096
    max_upload_bytes: int = 256 * 1024 * 1024
    max_spp: int = 1 << 20
    max_passes: int = 1 << 16
    max_time_budget_s: float = 24 * 3600.0
    max_renders: int = 8

    # Bytes of tile sums a coordinator keeps as it wrote them, so a commit need not read
    # them back (a hint only: queue/commit.py checks them against Redis).
    accumulator_cache_bytes: int = 64 << 20

    # Passes of one render queued ahead; pass k+window is queued when pass k completes.
    pass_window: int = 2
    # PT pass sizes double up to the power of two nearest this many paths per task,
    # so a task is long enough that queue overhead stays small (see queue/schedule.py).
    task_paths: int = 1 << 17

    # Final jobs' keys expire after this long (0: never); so do their scenes and blobs
    # once no job that is not expired uses them.
    job_retention_s: int = 7 * 24 * 3600
    # An uploaded blob that no job uses expires after this long.
    blob_unreferenced_ttl_s: int = 24 * 3600
    # Blobs one principal may name by hash at once (the newest uploaded or used); an
    # older one must be uploaded again (content-addressed, so it is stored once).
    max_blob_grants: int = 10_000

    web_dir: Path = REPO / "web"
    scenes_dir: Path = REPO / "renderer" / "scenes"


def is_loopback(host: str) -> bool:
    """Whether a bind address stays on this machine (what may serve without authentication)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False  # a name other than localhost may resolve to anything
