"""The worker under faults, with real processes: a finished result kept and its
report retried across a coordinator restart and a Redis restart, heartbeats
through a long scene build, a cancel that stops photon tracing, a memory budget
that bounds photon maps, and failover between coordinators. Images are compared
with the CLI's (image_compare.py gives the tolerance: at most 1 ulp)."""
import json
import signal

import httpx
import pytest
from cluster import CLI_BIN, SCENES, WORKER_BIN, cli_render, exr_from_bytes, free_port, scene_at, wait_until
from image_compare import compare
from test_end_to_end import freeze_holding_a_lease

pytestmark = pytest.mark.skipif(not (WORKER_BIN.exists() and CLI_BIN.exists()),
                                reason="snell-worker and snell are not built (make build)")

SIZE = 32


def job_body(renders: list[dict], seed: int = 0, tile_size: int = 16, size: int = SIZE, name: str = "cornell") -> dict:
    scene = json.loads((SCENES / f"{name}.json").read_text())
    scene.setdefault("camera", {}).update(width=size, height=size)
    return {"scene": scene, "renders": renders, "tile_size": tile_size, "seed": seed}


def submit(cluster, body, files=None, url=None) -> dict:
    r = cluster.submit(body, files, url)
    assert r.status_code == 201, r.text
    return r.json()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out, made = tmp_path_factory.mktemp("references"), {}

    def render(integrator: str, units: int, seed: int, params=None):
        key = (integrator, units, seed, json.dumps(params))
        if key not in made:
            _, path = scene_at("cornell", out, SIZE, SIZE)
            made[key] = cli_render(path, out / f"{len(made)}.exr", integrator, units, seed, params=params)
        return made[key]
    return render


def progress(cluster, job_id: str, url=None) -> int:
    return sum(r["passes_done"] * r["tiles_per_pass"] + r["tiles_done_current_pass"]
               for r in cluster.job(job_id, url)["renders"])


def hold_a_finished_result(cluster, worker, outage):
    """Freeze the worker while it holds a lease, start the outage, let the worker
    go on: it finishes that tile with nobody to take the result, and keeps it."""
    freeze_holding_a_lease(cluster, worker)
    outage()
    worker.proc.popen.send_signal(signal.SIGCONT)
    wait_until(lambda: "keeping the result" in worker.proc.log_text(), 120, "the worker to keep its result")


# Leases outlive the outages here, so the result kept is the one delivered (a
# reclaimed lease would make it stale, which is correct but proves less).
LONG_LEASES = {"lease_timeout_s": 60.0}


def test_a_result_finished_while_the_coordinator_is_down_is_delivered_after_its_restart(make_cluster, reference):
    cluster = make_cluster(**LONG_LEASES)
    worker = cluster.add_worker()
    job = submit(cluster, job_body([{"name": "pt", "integrator": "pt", "spp": 64}], seed=11))
    wait_until(lambda: progress(cluster, job["id"]) >= 2, 60, "some progress")
    hold_a_finished_result(cluster, worker, cluster.coordinator.stop)
    cluster.coordinator.start()
    done = cluster.wait_job(job["id"], 120)
    assert done["status"] == "done", done["error"]
    compare(cluster.exr(job["id"], "pt"), reference("pt", 64, 11))
    assert "delivered after" in worker.proc.log_text()
    assert cluster.metrics()["snell_tasks_reclaimed_total"] == 0  # the lease was never lost, nothing rendered twice


def test_a_result_finished_while_redis_is_down_is_delivered_after_its_restart(make_cluster, reference):
    cluster = make_cluster(**LONG_LEASES)
    worker = cluster.add_worker()
    job = submit(cluster, job_body([{"name": "pm", "integrator": "pm", "passes": 6,
                                     "params": {"photons_per_pass": 20000}}], seed=12))
    wait_until(lambda: progress(cluster, job["id"]) >= 2, 60, "some progress")
    hold_a_finished_result(cluster, worker, lambda: cluster.redis.restart(
        down=lambda: (worker.proc.popen.send_signal(signal.SIGCONT),
                      wait_until(lambda: "keeping the result" in worker.proc.log_text(), 120, "a kept result"))))
    done = cluster.wait_job(job["id"], 120)
    assert done["status"] == "done", done["error"]
    compare(cluster.exr(job["id"], "pm"), reference("pm", 6, 12, {"photons_per_pass": 20000}))
    assert "delivered after" in worker.proc.log_text()
    assert worker.proc.alive()


def grid_obj(n: int) -> bytes:
    """An n x n grid of quads as 2 n^2 triangles: a mesh that takes a while to import."""
    lines = [f"v {i / n - 0.5:.5f} 0.3 {j / n - 0.5:.5f}" for j in range(n + 1) for i in range(n + 1)]
    for j in range(n):
        for i in range(n):
            a = j * (n + 1) + i + 1
            lines += [f"f {a} {a + 1} {a + n + 2}", f"f {a} {a + n + 2} {a + n + 1}"]
    return ("\n".join(lines) + "\n").encode()


def test_a_scene_build_longer_than_the_lease_timeout_keeps_its_lease(make_cluster, capsys):
    # Importing and building 320k triangles takes about 2 s here, four lease
    # timeouts: without heartbeats during the build, the other worker would
    # reclaim the task meanwhile.
    cluster = make_cluster(workers=2, lease_timeout_s=0.5, heartbeat_ms=100)
    body = job_body([{"name": "pt", "integrator": "pt", "spp": 1}], size=16, tile_size=16)
    body["scene"]["shapes"].append({"mesh": {"file": "grid.obj"}, "material": {"diffuse": {"reflectance": [0.5] * 3}}})
    job = submit(cluster, body, files={"grid.obj": grid_obj(400)})
    done = cluster.wait_job(job["id"], 120)
    assert done["status"] == "done", done["error"]
    assert cluster.metrics()["snell_tasks_reclaimed_total"] == 0
    builds = [line for w in cluster.workers for line in w.proc.log_text().splitlines() if "built scene" in line]
    assert len(builds) == 1, builds  # one worker built it, once
    with capsys.disabled():
        print(f"\n  {builds[0].split('snell-worker: ')[1]}")


def test_cancel_stops_photon_tracing(make_cluster):
    cluster = make_cluster()
    # A photon map this large takes minutes to trace on one thread, and more
    # than the worker's budget: it ends by the cancel, or it ends over budget.
    worker = cluster.add_worker(extra=["--memory-budget", "2G"])
    job = submit(cluster, job_body([{"name": "pm", "integrator": "pm", "passes": 2,
                                     "params": {"photons_per_pass": 100_000_000}}], tile_size=32))
    wait_until(lambda: cluster.job(job["id"])["status"] == "running", 60, "the pm job to start")
    r = httpx.delete(f"{cluster.url}/api/v1/jobs/{job['id']}", headers=cluster.headers())
    assert r.json()["status"] == "cancelled"
    wait_until(lambda: "job cancelled" in worker.proc.log_text(), 60, "the worker to stop tracing")
    log = worker.proc.log_text()
    assert "over the memory budget" not in log and "built scene" in log
    other = submit(cluster, job_body([{"name": "pt", "integrator": "pt", "spp": 2}], size=16))
    assert cluster.wait_job(other["id"], 60)["status"] == "done"  # the worker moved on


def peak_rss(worker) -> int:
    """The worker's peak resident set (VmHWM), in bytes, as the kernel counts it."""
    for line in open(f"/proc/{worker.proc.pid}/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
    raise RuntimeError("no VmHWM")


def test_a_photon_map_over_the_memory_budget_fails_its_job_by_name_without_growing_the_worker(make_cluster):
    cluster = make_cluster()
    budget = 8 << 20
    worker = cluster.add_worker(extra=["--memory-budget", str(budget)])
    warm = submit(cluster, job_body([{"name": "pm", "integrator": "pm", "passes": 1,
                                      "params": {"photons_per_pass": 20000}}], size=16))
    assert cluster.wait_job(warm["id"], 60)["status"] == "done"
    before = peak_rss(worker)
    # 10^7 photons make a map of about 300 MB on this scene.
    job = submit(cluster, job_body([{"name": "pm", "integrator": "pm", "passes": 1,
                                     "params": {"photons_per_pass": 10_000_000}}], size=16))
    failed = cluster.wait_job(job["id"], 60)
    assert failed["status"] == "failed", failed
    assert failed["error"]["field"] == "renders[0].params.photons_per_pass", failed["error"]
    assert "memory budget" in failed["error"]["message"] and "photon map" in failed["error"]["message"]
    # Tracing stopped at the budget: what it stored is bounded by it (plus the
    # chunks in flight, 4096 photons each), far below the 300 MB map.
    grown = peak_rss(worker) - before
    assert grown < budget + (16 << 20), f"peak RSS grew by {grown / 1e6:.0f} MB"
    after = submit(cluster, job_body([{"name": "pt", "integrator": "pt", "spp": 2}], size=16))
    assert cluster.wait_job(after["id"], 60)["status"] == "done" and worker.proc.alive()


def test_a_worker_skips_an_unreachable_coordinator_address(make_cluster, reference):
    cluster = make_cluster()
    dead = f"127.0.0.1:{free_port()}"
    worker = cluster.add_worker([dead, cluster.coordinator])
    job = submit(cluster, job_body([{"name": "pt", "integrator": "pt", "spp": 8}], seed=13))
    done = cluster.wait_job(job["id"], 60)
    assert done["status"] == "done", done["error"]
    compare(cluster.exr(job["id"], "pt"), reference("pt", 8, 13))
    assert f"coordinator {dead} unreachable" in worker.proc.log_text()


def test_workers_fail_over_when_their_coordinator_dies(make_cluster, reference):
    cluster = make_cluster(coordinators=2)
    a, b = cluster.coordinators
    workers = [cluster.add_worker([a, b]), cluster.add_worker([a, b])]
    job = submit(cluster, job_body([{"name": "pt", "integrator": "pt", "spp": 96}], seed=14), url=b.url)
    wait_until(lambda: progress(cluster, job["id"], b.url) >= 4, 60, "some progress")
    a.stop()
    done = cluster.wait_job(job["id"], 120, url=b.url)
    assert done["status"] == "done", done["error"]
    r = httpx.get(f"{b.url}/api/v1/jobs/{job['id']}/renders/pt.exr", timeout=30, headers=cluster.headers())
    compare(exr_from_bytes(r.content, cluster.log_dir), reference("pt", 96, 14))
    for w in workers:
        assert f"failing over to coordinator {b.grpc_address}" in w.proc.log_text()
        assert w.proc.alive()
