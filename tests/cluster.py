"""Real processes for service tests: a redis-server in a temp dir, coordinators and
snell-worker processes, all on 127.0.0.1 and free ports (or, given `netns` and
`host`, inside a network namespace on that host's address: tests/netns/). Every
process is started here and stopped by its own PID, never by name."""
import atexit
import functools
import http.server
import json
import os
import signal
import socket
import ssl
import subprocess
import tempfile
import threading
import time
from contextlib import closing, contextmanager
from pathlib import Path

import httpx
import numpy as np
import OpenImageIO as oiio

REPO = Path(__file__).resolve().parents[1]
BUILD = REPO / os.environ.get("BUILD", "build")
GEN_PYTHON = BUILD / "gen" / "python"
VENV_BIN = REPO / ".venv" / "bin"
WORKER_BIN = BUILD / "service" / "worker" / "snell-worker"
CLI_BIN = BUILD / "renderer" / "snell"
SCENES = REPO / "renderer" / "scenes"
START_TIMEOUT_S = 30.0


def free_port() -> int:
    with closing(socket.socket(socket.AF_INET, socket.SOCK_STREAM)) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def serve_directory(directory: Path):
    """A static web server for `directory` on a free port of 127.0.0.1 (a site of
    another origin than the coordinator's); yields its base URL."""
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(directory))
    handler.log_message = lambda *a, **k: None
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()


def child_env(**extra: str) -> dict:
    """The environment of child processes: the generated proto modules importable."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(GEN_PYTHON), env.get("PYTHONPATH", "")) if p)
    env.update(extra)
    return env


def wait_until(predicate, timeout: float, what: str, interval: float = 0.05):
    """Poll predicate() until it returns something truthy; fail after timeout seconds."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(interval)


STARTED: list["Process"] = []


@atexit.register
def _kill_survivors() -> None:
    """A safety net if a test run is interrupted: kill the processes started here, by PID."""
    for p in STARTED:
        p.kill()


class Process:
    """One child process with its log file; stop() and kill() act on this PID only.
    Each runs in a session of its own, so a Ctrl-C of pytest reaches only pytest,
    which then stops its processes one by one."""

    def __init__(self, name: str, argv: list[str], log_dir: Path, env: dict | None = None, netns: str | None = None):
        self.name, self.argv = name, argv
        self.log_path = log_dir / f"{name}.log"
        self.log = open(self.log_path, "ab")
        # `ip netns exec` execs the command in place, so the PID is the process's own.
        prefix = ["ip", "netns", "exec", netns] if netns else []
        self.popen = subprocess.Popen(prefix + argv, stdout=self.log, stderr=subprocess.STDOUT,
                                      env=env or child_env(), start_new_session=True)
        self.pid = self.popen.pid
        STARTED.append(self)

    def alive(self) -> bool:
        return self.popen.poll() is None

    def stop(self, timeout: float = 10.0) -> int | None:
        """SIGTERM, then SIGKILL if it has not exited after timeout; returns the exit code."""
        if self.alive():
            self.popen.send_signal(signal.SIGTERM)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self.kill()
        self.log.close()
        return self.popen.returncode

    def kill(self) -> None:
        if self.alive():
            self.popen.send_signal(signal.SIGKILL)
            self.popen.wait(10)

    def log_text(self) -> str:
        return self.log_path.read_text(errors="replace")


class RedisServer:
    """redis-server on a free port of 127.0.0.1 (or on `host`:`port`, inside network
    namespace `netns`), in a directory of its own.

    Options: `appendonly` (AOF, fsync every second unless `appendfsync` says
    otherwise), `user`/`password` (an ACL user, and the default user off), or
    `password` alone (requirepass: the default user's password, as the
    manifests run Redis; with the default user off, Redis 7 drops every MULTI/EXEC
    when it replays an AOF, see tests/deploy/), `tls` (cert, key, CA files: the
    port speaks only TLS). stop() and start() (or restart()) come back on the
    same port with the same directory, so an AOF is read again."""

    def __init__(self, log_dir: Path, appendonly: bool = False, appendfsync: str = "everysec",
                 user: str | None = None, password: str | None = None, tls: tuple[Path, Path, Path] | None = None,
                 host: str = "127.0.0.1", port: int | None = None, netns: str | None = None):
        self.port, self.log_dir, self.host, self.netns = port or free_port(), log_dir, host, netns
        self.dir = Path(tempfile.mkdtemp(prefix="redis-", dir=log_dir))
        self.argv = ["redis-server", "--bind", host, "--dir", str(self.dir), "--save", "",
                     "--appendonly", "yes" if appendonly else "no", "--appendfsync", appendfsync,
                     "--protected-mode", "yes"]
        self.argv += ["--port", "0", "--tls-port", str(self.port), "--tls-cert-file", str(tls[0]),
                      "--tls-key-file", str(tls[1]), "--tls-ca-cert-file", str(tls[2]),
                      "--tls-auth-clients", "no"] if tls else ["--port", str(self.port)]
        if user:
            self.argv += ["--user", "default", "off", "--user", user, "on", f">{password}", "~*", "&*", "+@all"]
        elif password:
            self.argv += ["--requirepass", password]
        self.tls = tls
        creds = f"{user or ''}:{password}@" if password else ""
        self.url = f"{'rediss' if tls else 'redis'}://{creds}{host}:{self.port}/0"
        self.starts = 0
        self.start()

    def start(self) -> None:
        self.starts += 1
        self.proc = Process(f"redis-{self.port}-{self.starts}", self.argv, self.log_dir, netns=self.netns)
        wait_until(self._pings, START_TIMEOUT_S, "redis-server")

    def _pings(self) -> bool:
        if not self.proc.alive():
            raise RuntimeError(f"redis-server exited:\n{self.proc.log_text()}")
        try:
            return bool(self.client().ping())
        except Exception:  # not up yet, whatever the error
            return False

    def client(self):
        import redis
        return redis.Redis.from_url(self.url, **({"ssl_ca_certs": str(self.tls[2])} if self.tls else {}),
                                    socket_timeout=5)

    def restart(self, down=None) -> None:
        """Stop Redis keeping its data (SHUTDOWN SAVE writes a snapshot even with saving
        off, and fsyncs an AOF), run down() while it is gone, then start it again on the
        same port and directory."""
        try:
            self.client().shutdown(save=True)
        except Exception:  # the connection drops as Redis exits, whatever redis-py makes of it
            pass
        self.proc.popen.wait(30)
        self.proc.stop()
        if down:
            down()
        self.start()

    def stop(self, kill: bool = False) -> None:
        """SIGTERM (Redis fsyncs its AOF and exits), or SIGKILL (no last fsync); start() again
        comes back on the same port and directory."""
        if kill:
            self.proc.kill()
        self.proc.stop()


class Coordinator:
    """snell-coordinator on fixed ports, so a restart comes back where workers look."""

    def __init__(self, redis_url: str, log_dir: Path, http_ca: Path | None = None, host: str = "127.0.0.1",
                 netns: str | None = None, http_port: int | None = None, grpc_port: int | None = None, **settings):
        self.redis_url, self.log_dir, self.host, self.netns = redis_url, log_dir, host, netns
        self.http_port, self.grpc_port = http_port or free_port(), grpc_port or free_port()
        self.settings = {"lease_timeout_s": 2.0, "heartbeat_ms": 300, "log_level": "warning", **settings}
        if host != "127.0.0.1":
            self.settings.update(http_host=host, grpc_host=host)
        self.verify = ssl.create_default_context(cafile=str(http_ca)) if http_ca else True  # for https
        self.starts = 0
        self.start()

    @property
    def url(self) -> str:
        scheme = "https" if self.settings.get("tls_cert_file") else "http"
        return f"{scheme}://{self.host}:{self.http_port}"

    @property
    def grpc_address(self) -> str:
        return f"{self.host}:{self.grpc_port}"

    def start(self) -> None:
        argv = [str(VENV_BIN / "snell-coordinator"), "--redis-url", self.redis_url,
                "--http-port", str(self.http_port), "--grpc-port", str(self.grpc_port)]
        for name, value in self.settings.items():
            if value is None:  # None: the coordinator's default (e.g. tokens_file=None for no tokens)
                continue
            if isinstance(value, bool):
                argv.append(f"--{'' if value else 'no-'}{name.replace('_', '-')}")
                continue
            for item in value if isinstance(value, list) else [value]:
                argv += [f"--{name.replace('_', '-')}", str(item)]
        self.starts += 1
        self.proc = Process(f"coordinator-{self.host}-{self.http_port}-{self.starts}", argv, self.log_dir,
                            netns=self.netns)
        wait_until(self._healthy, START_TIMEOUT_S, f"coordinator on {self.http_port}")

    def _healthy(self) -> bool:
        if not self.proc.alive():
            raise RuntimeError(f"coordinator exited:\n{self.proc.log_text()}")
        try:
            return httpx.get(f"{self.url}/healthz", timeout=1, verify=self.verify).status_code == 200
        except httpx.HTTPError:
            return False

    def restart(self) -> None:
        self.proc.stop()
        self.start()

    def stop(self) -> None:
        self.proc.stop()


class Worker:
    """snell-worker; `coordinator` may be a list of coordinators or addresses, tried in
    order; `netns`: run inside that network namespace."""

    def __init__(self, coordinator: "Coordinator | list", log_dir: Path, threads: int = 1, name: str | None = None,
                 extra: list[str] | None = None, token_file: Path | None = None, netns: str | None = None):
        if not WORKER_BIN.exists():
            raise FileNotFoundError(f"{WORKER_BIN} is not built (make build)")
        self.name = name or f"worker-{free_port()}"
        targets = coordinator if isinstance(coordinator, list) else [coordinator]
        addresses = ",".join(t if isinstance(t, str) else t.grpc_address for t in targets)
        argv = [str(WORKER_BIN), "--coordinator", addresses, "--threads", str(threads),
                "--id", self.name] + (["--token-file", str(token_file)] if token_file else []) + (extra or [])
        self.proc = Process(self.name, argv, log_dir, netns=netns)

    def stop(self, timeout: float = 10.0) -> int | None:
        return self.proc.stop(timeout)

    def kill(self) -> None:
        self.proc.kill()


# The principals every test cluster knows, by name: (role, token). Tokens are
# made per cluster; their hashes go in the cluster's tokens file.
PRINCIPALS = {"admin": "admin", "alice": "user", "bob": "user", "worker": "worker"}


def make_tokens(directory: Path) -> tuple[Path, dict[str, str]]:
    """A tokens file with one fresh token per principal of PRINCIPALS; returns (file, tokens by principal)."""
    from snell_service.core.auth import Role
    from snell_service.tokens import add_token
    path = directory / "tokens.json"
    tokens = {name: add_token(path, name, Role(role)) for name, role in PRINCIPALS.items()}
    (directory / "worker.token").write_text(tokens["worker"] + "\n")
    return path, tokens


class Cluster:
    """Redis, coordinators and workers for one test; stop() ends exactly those processes.

    Every cluster has tokens for the PRINCIPALS: HTTP helpers act as `alice`
    (a user) unless told otherwise, workers present the worker token."""

    def __init__(self, log_dir: Path, coordinators: int = 1, workers: int = 0, threads: int = 1,
                 redis: dict | None = None, **settings):
        self.log_dir = log_dir
        self.tokens_file, self.tokens = make_tokens(log_dir)
        settings.setdefault("tokens_file", self.tokens_file)
        self.redis = RedisServer(log_dir, **(redis or {}))  # redis: RedisServer options
        self.coordinators: list[Coordinator] = []
        self.workers: list[Worker] = []
        try:
            for _ in range(coordinators):
                self.add_coordinator(**settings)
            for _ in range(workers):
                self.add_worker(threads=threads)
        except BaseException:
            self.stop()
            raise

    @property
    def coordinator(self) -> Coordinator:
        return self.coordinators[0]

    @property
    def url(self) -> str:
        return self.coordinator.url

    def add_coordinator(self, **settings) -> Coordinator:
        settings.setdefault("tokens_file", self.tokens_file)
        self.coordinators.append(Coordinator(self.redis.url, self.log_dir, **settings))
        return self.coordinators[-1]

    def add_worker(self, coordinator: "Coordinator | list | None" = None, threads: int = 1, **kw) -> Worker:
        kw.setdefault("token_file", self.log_dir / "worker.token")
        self.workers.append(Worker(coordinator or self.coordinator, self.log_dir, threads, **kw))
        return self.workers[-1]

    def stop(self) -> None:
        for w in self.workers:
            w.stop()
        for c in self.coordinators:
            c.stop()
        self.redis.stop()

    def wait_parsers_ready(self, timeout: float = 60) -> None:
        """Until every coordinator's parsing processes have started (/healthz "parsers"):
        a benchmark waits out their start-up, about a CPU second each, before it measures."""
        for c in self.coordinators:
            wait_until(lambda: httpx.get(f"{c.url}/healthz", timeout=5, verify=c.verify).json().get("parsers")
                       == "ready", timeout, "the coordinator's parsing processes to start")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()

    # --- HTTP helpers ---------------------------------------------------------

    def headers(self, who: str = "alice") -> dict[str, str]:
        """The Authorization header of a principal of PRINCIPALS."""
        return {"Authorization": f"Bearer {self.tokens[who]}"}

    def submit(self, job: dict, files: dict[str, bytes] | None = None, url: str | None = None,
               who: str = "alice") -> httpx.Response:
        url = f"{url or self.url}/api/v1/jobs"
        if files:
            parts = [("job", (None, json.dumps(job), "application/json"))]
            parts += [("files", (name, data, "application/octet-stream")) for name, data in files.items()]
            return httpx.post(url, files=parts, timeout=30, headers=self.headers(who),
                              verify=self.coordinator.verify)
        return httpx.post(url, json=job, timeout=30, headers=self.headers(who),
                          verify=self.coordinator.verify)

    def job(self, job_id: str, url: str | None = None, who: str = "alice") -> dict:
        r = httpx.get(f"{url or self.url}/api/v1/jobs/{job_id}", timeout=30, headers=self.headers(who),
                      verify=self.coordinator.verify)
        r.raise_for_status()
        return r.json()

    def wait_job(self, job_id: str, timeout: float, url: str | None = None, who: str = "alice") -> dict:
        def final():
            j = self.job(job_id, url, who)
            return j if j["status"] in ("done", "failed", "cancelled") else None
        return wait_until(final, timeout, f"job {job_id} to end", interval=0.1)

    def exr(self, job_id: str, render: str, path: Path | None = None, who: str = "alice") -> dict:
        r = httpx.get(f"{self.url}/api/v1/jobs/{job_id}/renders/{render}.exr", timeout=30,
                      headers=self.headers(who), verify=self.coordinator.verify)
        r.raise_for_status()
        return exr_from_bytes(r.content, self.log_dir)

    def metrics(self) -> dict[str, float]:
        text = httpx.get(f"{self.url}/metrics", timeout=10, headers=self.headers("admin"),
                         verify=self.coordinator.verify).text
        return parse_metrics(text)


def parse_metrics(text: str) -> dict[str, float]:
    """Prometheus text read by prometheus_client's own parser (which refuses what
    Prometheus would not scrape): sample name, with its labels as Prometheus prints
    them (`snell_jobs{status="done"}`), to value."""
    return metric_families(text)[0]


def metric_families(text: str) -> tuple[dict[str, float], dict[str, str]]:
    """parse_metrics()'s samples, and each family's type (counter, gauge...) by name."""
    from prometheus_client.parser import text_string_to_metric_families
    values, types = {}, {}
    for family in text_string_to_metric_families(text):
        types[family.name] = family.type
        for s in family.samples:
            labels = ",".join(f'{k}="{v}"' for k, v in sorted(s.labels.items()))
            values[s.name + (f"{{{labels}}}" if labels else "")] = s.value
    return values, types


# --- images -----------------------------------------------------------------------

def read_exr(path: Path) -> dict:
    """An EXR of the CLI/service layout as arrays: rgb (h,w,3), variance (h,w,3), samples (h,w), error (h,w)."""
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise RuntimeError(oiio.geterror())
    spec = inp.spec()
    data = inp.read_image(0, 0, 0, spec.nchannels, oiio.FLOAT)
    names = list(spec.channelnames)
    inp.close()
    pick = lambda *ch: np.stack([data[..., names.index(c)] for c in ch], axis=-1)  # noqa: E731
    return {"rgb": pick("R", "G", "B"), "variance": pick("variance.R", "variance.G", "variance.B"),
            "samples": data[..., names.index("samples")], "x": spec.x, "y": spec.y,
            "error": data[..., names.index("error")] if "error" in names else None,
            "full_width": spec.full_width, "full_height": spec.full_height, "channels": names,
            "meta": {a.name: a.value for a in spec.extra_attribs if a.name.startswith("snell:")}}


def exr_from_bytes(data: bytes, tmp_dir: Path) -> dict:
    fd, path = tempfile.mkstemp(suffix=".exr", dir=tmp_dir)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    return read_exr(Path(path))


def cli_render(scene: Path, out: Path, integrator: str, units: int, seed: int = 0, threads: int = 2,
               params: dict | None = None, timeout: float = 600) -> dict:
    """`snell render` of a scene file; returns the EXR read back."""
    budget = ["--spp", str(units)] if integrator == "pt" else ["--passes", str(units)]
    argv = [str(CLI_BIN), "render", str(scene), "--integrator", integrator, *budget, "--seed", str(seed),
            "--threads", str(threads), "-o", str(out)]
    for name, value in (params or {}).items():
        argv += ["--param", f"{name}={json.dumps(value) if isinstance(value, bool) else value}"]
    subprocess.run(argv, check=True, timeout=timeout, capture_output=True)
    return read_exr(out)


def scene_at(name: str, tmp_dir: Path, width: int, height: int) -> tuple[dict, Path]:
    """An example scene at another resolution, written beside copies of its mesh files."""
    src = SCENES / f"{name}.json"
    scene = json.loads(src.read_text())
    scene.setdefault("camera", {}).update(width=width, height=height)
    out = tmp_dir / f"{name}-{width}x{height}.json"
    for shape in scene.get("shapes", []):
        mesh_file = shape.get("mesh", {}).get("file")
        if mesh_file:
            target = tmp_dir / mesh_file
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes((src.parent / mesh_file).read_bytes())
    out.write_text(json.dumps(scene))
    return scene, out


def mesh_files(scene: dict, base: Path) -> dict[str, bytes]:
    return {s["mesh"]["file"]: (base / s["mesh"]["file"]).read_bytes()
            for s in scene.get("shapes", []) if s.get("mesh", {}).get("file")}
