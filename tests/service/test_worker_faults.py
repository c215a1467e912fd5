"""The worker under faults, with real processes: a finished result kept and its
report retried across a coordinator restart and a Redis restart, heartbeats
through a long scene build, a cancel that stops photon tracing, a memory budget
that bounds photon maps, and failover between coordinators. Images are compared
with the CLI's (image_compare.py gives the tolerance: at most 1 ulp)."""
import json
import signal

import httpx
import pytest
from cluster import CLI_BIN, WORKER_BIN, cli_render, exr_from_bytes, free_port, scene_at, wait_until
import test_end_to_end as end_to_end
from image_compare import compare
from test_end_to_end import freeze_holding_a_lease, held_leases, submit


pytestmark = pytest.mark.skipif(not (WORKER_BIN.exists() and CLI_BIN.exists()),
                                reason="snell-worker and snell are not built (make build)")

SIZE = 32


def job_body(renders: list[dict], seed: int = 0, tile_size: int = 16, size: int = SIZE) -> dict:
    return end_to_end.job_body("cornell", renders, seed=seed, tile_size=tile_size, size=size)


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


def leases_of(cluster, worker) -> list:
    return held_leases(cluster.redis.client(), worker.name)


def hold_a_finished_result(cluster, worker, outage):
    """Freeze the worker while it holds a lease, start the outage, let the worker
    go on: it finishes that tile with nobody to take the result, and keeps it."""
    freeze_holding_a_lease(cluster, worker)
    outage()
    worker.proc.popen.send_signal(signal.SIGCONT)
    wait_until(lambda: "keeping the result" in worker.proc.log_text(), 120, "the worker to keep its result")


def assert_kept_results_delivered(worker) -> None:
    """Every result the worker kept was delivered in the end: accepted on a retry, or
    found committed (a try before the outage got through, but not its answer)."""
    log = worker.proc.log_text()
    kept = [line.split("keeping the result of ")[1].split()[0] for line in log.splitlines() if "keeping the result" in line]
    assert kept
    for lease in kept:
        assert f"{lease} delivered after" in log or f"{lease} found its task committed" in log, log


# Leases outlive the outages here, so the result kept is the one delivered (a
# reclaimed lease would make it stale, which is correct but proves less). Tasks
# whose Lease reply the stopping coordinator never sent come back only after
# this timeout, so it is no longer than it needs to be.
LONG_LEASES = {"lease_timeout_s": 20.0}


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
    assert_kept_results_delivered(worker)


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
    assert_kept_results_delivered(worker)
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
    worker = cluster.add_worker()
    # 2e7 photons make a map of about 1.2 GB on this scene, tens of seconds of
    # tracing on one thread: a cancel that photon tracing heeded leaves the
    # worker far smaller than that.
    job = submit(cluster, job_body([{"name": "pm", "integrator": "pm", "passes": 2,
                                     "params": {"photons_per_pass": 20_000_000}}], tile_size=32))
    wait_until(lambda: leases_of(cluster, worker), 60, "the pm task to be leased")
    r = httpx.delete(f"{cluster.url}/api/v1/jobs/{job['id']}", headers=cluster.headers())
    assert r.json()["status"] == "cancelled"
    wait_until(lambda: "cancelled" in worker.proc.log_text().split("built scene", 1)[-1], 120,
               "the worker to stop tracing")
    assert peak_rss(worker) < 512 << 20, f"peak RSS {peak_rss(worker) / 1e6:.0f} MB"
    other = submit(cluster, job_body([{"name": "pt", "integrator": "pt", "spp": 2}], size=16))
    assert cluster.wait_job(other["id"], 60)["status"] == "done"  # the worker moved on


def peak_rss(worker) -> int:
    """The worker's peak resident set (VmHWM), in bytes, as the kernel counts it."""
    for line in open(f"/proc/{worker.proc.pid}/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
    raise RuntimeError("no VmHWM")


def test_a_photon_map_over_the_memory_budget_fails_its_job_by_name_without_growing_the_worker(make_cluster):
    # The coordinator refuses at submit a photon map that no registered worker's
    # budget fits; this job comes before its worker, which must refuse it itself.
    cluster = make_cluster()
    job = submit(cluster, job_body([{"name": "pm", "integrator": "pm", "passes": 1,
                                     "params": {"photons_per_pass": 10_000_000}}], size=16))  # a map of ~300 MB
    budget = 8 << 20
    worker = cluster.add_worker(extra=["--memory-budget", str(budget)])
    failed = cluster.wait_job(job["id"], 60)
    assert failed["status"] == "failed", failed
    assert failed["error"]["field"] == "renders[0].params.photons_per_pass", failed["error"]
    assert "memory budget" in failed["error"]["message"] and "photon map" in failed["error"]["message"]
    # Tracing stopped at the budget: what it stored is bounded by it (plus the
    # chunks in flight, 4096 photons each), far below the 300 MB map. The
    # worker's peak RSS includes its start-up (gRPC, Embree, TBB: about 40 MB).
    assert peak_rss(worker) < (64 << 20) + budget, f"peak RSS {peak_rss(worker) / 1e6:.0f} MB"
    after = submit(cluster, job_body([{"name": "pt", "integrator": "pt", "spp": 2}], size=16))
    assert cluster.wait_job(after["id"], 60)["status"] == "done" and worker.proc.alive()
    seen = {w["worker_id"]: w for w in httpx.get(f"{cluster.url}/api/v1/workers", timeout=10,
                                                 headers=cluster.headers("admin")).json()["workers"]}
    assert seen[worker.name]["memory_budget_bytes"] == budget
    assert 0 < seen[worker.name]["rss_bytes"] < (64 << 20) + budget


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
