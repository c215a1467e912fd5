"""Part `api`: the coordinator's HTTP side under big requests and load, through the
real service (tests/cluster.py: redis-server, a coordinator, a worker, loopback).

A probe thread asks /healthz every 10 ms throughout. Phases, each with the probe's
latencies recorded separately:
- idle: the probe alone (the baseline of every /healthz figure);
- upload: a 50 MB OBJ uploaded with a job (multipart; split and hashed off the loop);
- inline: a job with a 16 MB inline mesh (JSON parsed and checked in a parsing process);
- exr: a 2048x2048 render's EXR read three times (encoded on a thread);
- submits: 200 concurrent small submissions; accept latency p50/p99, against one
  submission on an idle coordinator.
The coordinator's RSS is read before and after (psutil)."""
import asyncio
import json
import multiprocessing
import statistics
import time

import httpx
import numpy as np

from .common import Env, REPO, cluster_module

SMALL = {"scene": {"camera": {"width": 8, "height": 8},
                   "shapes": [{"sphere": {"radius": 1}, "emission": {"radiance": [1, 1, 1]}}]},
         "renders": [{"name": "pt", "integrator": "pt", "spp": 1}], "tile_size": 8}


PHASES = ("idle", "upload", "inline", "render", "exr", "submits", "after")


def _probe(url: str, interval: float, phase, stop, out) -> None:
    """GET /healthz every `interval` s until `stop`; puts {phase: [ms, ...]} on `out`."""
    samples: dict[str, list[float]] = {}
    with httpx.Client(timeout=30) as client:
        while not stop.is_set():
            t0 = time.perf_counter()
            ok = client.get(f"{url}/healthz").status_code == 200
            ms = (time.perf_counter() - t0) * 1000
            samples.setdefault(PHASES[phase.value], []).append(ms if ok else float("inf"))
            time.sleep(max(0.0, interval - ms / 1000))
    out.put(samples)


class Probe:
    """The /healthz probe in a process of its own, so that the harness's own big
    requests (building a 50 MB body, reading a 117 MB EXR) cannot starve it of the GIL."""

    def __init__(self, url: str, interval: float = 0.01):
        ctx = multiprocessing.get_context("spawn")
        self._phase, self._stop, self._out = ctx.Value("i", 0), ctx.Event(), ctx.Queue()
        self._proc = ctx.Process(target=_probe, args=(url, interval, self._phase, self._stop, self._out), daemon=True)
        self.samples: dict[str, list[float]] = {}

    def start(self) -> None:
        self._proc.start()

    @property
    def phase(self) -> str:
        return PHASES[self._phase.value]

    @phase.setter
    def phase(self, name: str) -> None:
        self._phase.value = PHASES.index(name)

    def finish(self) -> None:
        self._stop.set()
        self.samples = self._out.get(timeout=60)
        self._proc.join(30)


def pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def obj_of_bytes(size: int) -> bytes:
    """An OBJ of about `size` bytes: a strip of triangles."""
    lines, total, i = [], 0, 0
    while total < size:
        line = f"v {i * 0.001:.6f} {(i % 2) * 0.5:.6f} 0.000000\n"
        lines.append(line)
        total += len(line)
        i += 1
    faces = "".join(f"f {k + 1} {k + 2} {k + 3}\n" for k in range(0, i - 2, 50))
    return ("".join(lines) + faces).encode()


def inline_mesh_job(triangles: int) -> bytes:
    positions = ",".join(f"{i % 97 * 0.01:.4f},{i % 89 * 0.01:.4f},{i % 83 * 0.01:.4f}" for i in range(3 * triangles))
    indices = ",".join(str(i) for i in range(3 * triangles))
    return ('{"scene": {"camera": {"width": 8, "height": 8}, "shapes": [{"mesh": {"positions": [' + positions +
            '], "indices": [' + indices + ']}}]}, "renders": [{"name": "pt", "integrator": "pt", "spp": 1}]}').encode()


def concurrent_submits(url: str, headers: dict, n: int) -> tuple[list[float], list[int]]:
    async def one(client):
        t0 = time.perf_counter()
        r = await client.post(f"{url}/api/v1/jobs", json=SMALL, headers=headers)
        return (time.perf_counter() - t0) * 1000, r.status_code

    async def all_at_once():
        async with httpx.AsyncClient(timeout=120, limits=httpx.Limits(max_connections=n)) as client:
            return await asyncio.gather(*(one(client) for _ in range(n)))
    replies = asyncio.run(all_at_once())
    return [ms for ms, _ in replies], [s for _, s in replies]


def load(env: Env) -> dict:
    import psutil
    cluster = cluster_module()
    if not cluster.WORKER_BIN.exists():
        return {"skipped": f"{cluster.WORKER_BIN} is not built"}
    logs = env.work / "api-logs"
    logs.mkdir(parents=True, exist_ok=True)
    big = 50 << 20
    size = 256 if env.smoke else 2048
    with cluster.Cluster(logs, workers=1, threads=2, quota_jobs=10_000, max_upload_bytes=256 << 20) as c:
        headers = c.headers("alice")
        rss = psutil.Process(c.coordinator.proc.pid)
        rss_before = rss.memory_info().rss
        probe = Probe(c.url)
        probe.start()
        time.sleep(5.0)  # the idle baseline
        out: dict = {"phases": {}}

        # one idle submission: the baseline of the accept latency
        t0 = time.perf_counter()
        httpx.post(f"{c.url}/api/v1/jobs", json=SMALL, headers=headers, timeout=30).raise_for_status()
        idle_accept_ms = (time.perf_counter() - t0) * 1000

        probe.phase = "upload"
        mesh = obj_of_bytes(big // 8 if env.smoke else big)
        job = {**SMALL, "scene": {**SMALL["scene"], "shapes": [{"mesh": {"file": "big.obj"}}]}}
        t0 = time.perf_counter()
        r = httpx.post(f"{c.url}/api/v1/jobs", headers=headers, timeout=600,
                       files=[("job", (None, json.dumps(job))), ("files", ("big.obj", mesh))])
        out["upload"] = {"bytes": len(mesh), "status": r.status_code, "seconds": time.perf_counter() - t0}

        probe.phase = "inline"
        body = inline_mesh_job(20_000 if env.smoke else 200_000)
        t0 = time.perf_counter()
        r = httpx.post(f"{c.url}/api/v1/jobs", headers={**headers, "Content-Type": "application/json"},
                       content=body, timeout=600)
        out["inline"] = {"bytes": len(body), "status": r.status_code, "seconds": time.perf_counter() - t0}

        probe.phase = "render"  # not reported: the worker renders the image the EXR phase reads
        cornell = json.loads((REPO / "renderer" / "scenes" / "cornell.json").read_text())
        cornell["camera"].update(width=size, height=size)
        r = httpx.post(f"{c.url}/api/v1/jobs", headers=headers, timeout=60, json={
            "scene": cornell, "renders": [{"name": "pt", "integrator": "pt", "spp": 1}], "tile_size": 128})
        r.raise_for_status()
        exr_job = c.wait_job(r.json()["id"], 900)
        probe.phase = "exr"
        exr_s = []
        for _ in range(3):
            t0 = time.perf_counter()
            httpx.get(f"{c.url}/api/v1/jobs/{exr_job['id']}/renders/pt.exr", headers=headers,
                      timeout=300).raise_for_status()
            exr_s.append(time.perf_counter() - t0)
        out["exr"] = {"size": size, "status": exr_job["status"], "seconds": statistics.median(exr_s)}

        probe.phase = "submits"
        accept_ms, statuses = concurrent_submits(c.url, headers, 50 if env.smoke else 200)
        probe.phase = "after"
        time.sleep(1.0)
        probe.finish()
        rss_after = rss.memory_info().rss

    idle_p99 = pct(probe.samples["idle"], 99)
    for phase in ("idle", "upload", "inline", "exr", "submits"):
        v = probe.samples.get(phase, [])
        out["phases"][phase] = {"n": len(v), "healthz_p50_ms": pct(v, 50), "healthz_p99_ms": pct(v, 99),
                                "healthz_max_ms": max(v) if v else float("nan"),
                                "p99_over_idle": pct(v, 99) / idle_p99}
    accepted = [ms for ms, s in zip(accept_ms, statuses) if s == 201]
    out["submits"] = {"n": len(statuses), "accepted": len(accepted), "429": statuses.count(429),
                      "5xx": sum(s >= 500 for s in statuses), "accept_p50_ms": pct(accepted, 50),
                      "accept_p99_ms": pct(accepted, 99), "idle_accept_ms": idle_accept_ms,
                      "p50_over_idle": pct(accepted, 50) / idle_accept_ms,
                      "p99_over_idle": pct(accepted, 99) / idle_accept_ms}
    out["rss"] = {"before_mb": rss_before / 2**20, "after_mb": rss_after / 2**20, "after_over_before":
                  rss_after / rss_before}
    return out
