"""Faults across machines, with machines made of network namespaces (topology.py):
redis-server and coordinator A on host a, coordinator B on host b, a worker on
each of w1 and w2, every server bound to its host's own address. Each test
breaks one thing an operator's bad day breaks (a link, a coordinator, Redis, a
slow network) while a job renders, and then asserts that the job completes
with the image the CLI renders (tests/service/image_compare.py: equal sample
counts, colour within 1 float ulp, and almost every pixel bit-identical)."""
import re
import signal
import time

import httpx
import pytest
from cluster import CLI_BIN, VENV_BIN, WORKER_BIN, Process, wait_until
from image_compare import compare
from netcluster import REPORTS
from snell_service.queue import keys
from test_end_to_end import freeze_holding_a_lease, held_leases, job_body, progress, references, submit  # noqa: F401

pytestmark = pytest.mark.needs_built(WORKER_BIN, CLI_BIN)

# 64x64 Cornell box at this many spp, in 16x16 tiles (10 passes of 16 tasks), runs
# for seconds even on a quiet machine with the batched path tracer (192 spp took
# 7 s of two loaded workers, ~2.5 s quiet): long enough to still run when a fault
# is healed.
SPP = 384
SEED = 11  # one seed, so the CLI renders one reference for every test
REDIS_DOWN_S = 3.0  # longer than a lease timeout (2 s) and many heartbeats
LATENCY_MS = 25  # one way: a 50 ms round trip, a worker in another region
PROXY = __import__("pathlib").Path(__file__).with_name("latency_proxy.py")


def running(cluster, job_id: str) -> bool:
    return cluster.job(job_id)["status"] in ("queued", "running")


def pt(spp: int) -> list[dict]:
    return [{"name": "pt", "integrator": "pt", "spp": spp}]


def held_by(cluster, worker: str) -> set:
    """The tasks a worker holds leases on now."""
    return set(held_leases(cluster.redis.client(), worker))


def counter(cluster, name: str) -> float:
    return cluster.metrics().get(f"snell_{name}_total", 0.0)


def test_a_partitioned_worker_loses_its_lease_and_its_late_report_is_dropped(net, topo, references, capsys):
    cluster = net()
    w1, _ = cluster.add_worker("w1", cluster.a), cluster.add_worker("w2", cluster.b)
    # Twice the others' samples: the job must outlast the partition and the reclaim,
    # and the batched path tracer renders the usual job before the heal.
    job = submit(cluster, job_body("cornell", pt(2 * SPP), seed=SEED, tile_size=16))
    wait_until(lambda: progress(cluster, job["id"]) >= 4, 60, "some progress")
    held = set(freeze_holding_a_lease(cluster, w1))
    topo.partition("w1")  # w1's packets are lost from now on; it renders on, unaware
    w1.proc.popen.send_signal(signal.SIGCONT)
    tasks = [t.id for t in held]
    stale_before = counter(cluster, "results_stale_dropped")
    wait_until(lambda: counter(cluster, "tasks_reclaimed") >= 1 and not held_by(cluster, "w1") & held, 30,
               "w1's lease to be reclaimed")
    assert running(cluster, job["id"]), "the job ended before the heal: a late report could not double-count"
    topo.heal("w1")

    # w1 kept its finished result and retries the report. Either the report arrives
    # and the coordinator drops it as stale, or a heartbeat tells w1 first that the
    # lease is lost and w1 drops it itself; either way it is not merged (the sample
    # counts below would show it).
    def dropped() -> str | None:
        if counter(cluster, "results_stale_dropped") > stale_before:
            return "by the coordinator, as stale"
        log = w1.proc.log_text()
        if any(re.search(rf"result of {re.escape(t)}\S* (dropped|refused|not delivered)", log) for t in tasks):
            return "by w1, told its lease was lost"
        return None
    how = wait_until(dropped, 60, "w1's late report to be dropped")
    done = cluster.wait_job(job["id"], 120)
    assert done["status"] == "done", done["error"]
    figures = compare(cluster.exr(job["id"], "pt"), references("cornell", "pt", 2 * SPP, seed=SEED))
    assert w1.proc.alive()
    with capsys.disabled():
        print(f"\n  partition of w1 holding {len(held)} lease(s): reclaimed; late report dropped {how}; {figures}")


def test_killing_coordinator_a_moves_the_workers_to_b(net, references):
    cluster = net()
    workers = [cluster.add_worker(h, [cluster.a, cluster.b]) for h in ("w1", "w2")]
    require_failover(cluster, workers)
    job = submit(cluster, job_body("cornell", pt(SPP), seed=SEED, tile_size=16))
    wait_until(lambda: progress(cluster, job["id"]) >= 4, 60, "some progress")
    at_kill = tiles_done(cluster.a, cluster)
    assert running(cluster, job["id"]), "the job ended before A was killed"
    cluster.a.proc.kill()  # SIGKILL: no goodbye to the workers
    cluster.front = cluster.b
    done = cluster.wait_job(job["id"], 120)
    assert done["status"] == "done", done["error"]
    compare(cluster.exr(job["id"], "pt"), references("cornell", "pt", SPP, seed=SEED))
    after = tiles_done(cluster.b, cluster)
    assert all(after[w.name] > at_kill.get(w.name, 0) for w in workers), (at_kill, after)  # both moved to B
    assert all(w.proc.alive() for w in workers)


def tiles_done(coordinator, cluster) -> dict[str, int]:
    listed = httpx.get(f"{coordinator.url}/api/v1/workers", headers=cluster.headers("admin"), timeout=10)
    return {w["worker_id"]: w["tiles_done"] for w in listed.json()["workers"]}


def require_failover(cluster, workers) -> None:
    """snell-worker takes a coordinator list: with `--coordinator A,B` and A up, the
    workers register with A (one that took "A,B" for one unresolvable name would
    say it is unreachable: a failure, no longer a pending skip, since main's worker
    fails over)."""
    def registered_or_refused():
        if any("unreachable" in w.proc.log_text() for w in workers):
            return "refused"
        listed = httpx.get(f"{cluster.a.url}/api/v1/workers", headers=cluster.headers("admin")).json()["workers"]
        return "registered" if {w.name for w in workers} <= {x["worker_id"] for x in listed} else None
    if wait_until(registered_or_refused, 30, "the workers to register with A") == "refused":
        pytest.fail("snell-worker took --coordinator A,B for one address, not a list to fail over along")


@pytest.mark.parametrize("stop", ["sigterm", "sigkill"])
def test_redis_restarted_with_aof_mid_render_loses_nothing(net, references, stop):
    """Redis goes away for REDIS_DOWN_S and comes back from its AOF. SIGTERM: Redis
    writes the AOF on shutdown, nothing is lost. SIGKILL: up to the last second of
    writes (appendfsync everysec) can be lost; a commit lost that way leaves its
    task pending, so it is reclaimed and rendered again, and the image is the same."""
    cluster = net()
    cluster.add_worker("w1", cluster.a)
    cluster.add_worker("w2", cluster.b)
    job = submit(cluster, job_body("cornell", pt(SPP), seed=SEED, tile_size=16))
    wait_until(lambda: progress(cluster, job["id"]) >= 4, 60, "some progress")
    time.sleep(1.2)  # the job's record is older than the fsync window, as an accepted job an hour old is
    cluster.redis.stop(kill=stop == "sigkill")
    down_at = time.monotonic()
    for c in cluster.coordinators:  # both coordinators say so, and stay up
        assert httpx.get(f"{c.url}/healthz", timeout=30).status_code == 503
    time.sleep(max(0.0, REDIS_DOWN_S - (time.monotonic() - down_at)))
    cluster.redis.start()
    assert re.search(r"DB loaded from (append only file|disk)", cluster.redis.proc.log_text())
    assert cluster.job(job["id"])["status"] in ("queued", "running")
    done = cluster.wait_job(job["id"], 120)
    assert done["status"] == "done", done["error"]
    compare(cluster.exr(job["id"], "pt"), references("cornell", "pt", SPP, seed=SEED))
    assert all(p.proc.alive() for p in cluster.workers + cluster.coordinators)


def test_latency_on_a_worker_link_costs_round_trips_not_results(net, topo, log_dir, references, capsys):
    """The same job rendered by one worker, first on a direct link and then through
    a proxy adding LATENCY_MS each way. The overhead is printed, not asserted:
    timings on a shared machine are not a test (tests/bench/ measures)."""
    cluster = net()
    body = job_body("cornell", pt(32), seed=14, tile_size=16)
    direct = cluster.add_worker("w1", cluster.a)
    t_direct = timed_job(cluster, body)
    direct.stop()
    proxy = Process("latency-proxy", [str(VENV_BIN / "python"), str(PROXY), "--listen", "127.0.0.1:7000",
                                      "--target", cluster.a.grpc_address, "--delay-ms", str(LATENCY_MS)],
                    log_dir, netns=topo.ns("w1"))
    try:
        wait_until(lambda: "proxy" in proxy.log_text(), 30, "the proxy to listen")
        cluster.add_worker("w1", ["127.0.0.1:7000"], name="w1-slow")
        t_slow, job_id = timed_job(cluster, body, with_id=True)
    finally:
        proxy.stop()
    compare(cluster.exr(job_id, "pt"), references("cornell", "pt", 32, seed=14))
    totals = dict(kv.split("=") for kv in re.search(r"^totals (.*)$", proxy.log_text(), re.M).group(1).split())
    assert int(totals["up_chunks"]) > 0 and int(totals["down_chunks"]) > 0, totals
    tasks = int(cluster.redis.client().hget(keys.job(job_id), "leases") or 0)
    line = (f"latency +{LATENCY_MS} ms each way on w1's link: job {t_direct:.2f} s direct, {t_slow:.2f} s proxied "
            f"(x{t_slow / t_direct:.2f}, +{(t_slow - t_direct) * 1000 / max(tasks, 1):.0f} ms per task over "
            f"{tasks} tasks; {totals['up_chunks']} chunks up, {totals['down_chunks']} down); "
            "2 shared cores, indicative only")
    REPORTS.append(line)
    with capsys.disabled():
        print("\n  " + line)


def timed_job(cluster, body, with_id: bool = False):
    started = time.monotonic()
    job = submit(cluster, body)
    done = cluster.wait_job(job["id"], 120)
    elapsed = time.monotonic() - started
    assert done["status"] == "done", done["error"]
    return (elapsed, job["id"]) if with_id else elapsed
