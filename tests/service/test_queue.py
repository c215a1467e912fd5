"""Queue logic against a real redis-server and a real coordinator, over real gRPC.
A small Python client plays the worker, reporting a constant value, so these
tests need no renderer and check only leasing, reclaiming and committing."""
import threading
import time

import httpx
import pytest
from queue_client import QueueClient

from snell_service.queue import keys

LEASE_TIMEOUT_S = 1.0
SCENE = {"camera": {"width": 64, "height": 64}, "shapes": [{"sphere": {"radius": 1}}]}


def job_body(spp: int = 7, **kw) -> dict:
    return {"scene": SCENE, "renders": [{"name": "pt", "integrator": "pt", "spp": spp}], "tile_size": 32, **kw}


@pytest.fixture
def cluster(make_cluster):
    return make_cluster(lease_timeout_s=LEASE_TIMEOUT_S, heartbeat_ms=200, max_tries=3)


@pytest.fixture
def client(cluster):
    c = QueueClient(cluster.coordinator.grpc_address, "py-a")
    yield c
    c.close()


def submit(cluster, body=None) -> dict:
    r = cluster.submit(body or job_body())
    assert r.status_code == 201, r.text
    return r.json()


def test_a_lease_not_heartbeated_is_reclaimed_with_the_next_attempt_and_the_late_result_dropped(cluster, client):
    job = submit(cluster)
    first = client.lease()
    assert first.attempt == 1
    other = QueueClient(cluster.coordinator.grpc_address, "py-b")
    time.sleep(LEASE_TIMEOUT_S + 0.2)
    again = other.lease()
    assert (again.lease_id, again.attempt) == (first.lease_id, 2)
    assert not client.heartbeat(first).keep_going  # the old lease knows it lost
    late = client.report(first)
    assert not late.accepted and "stale" in late.reason
    assert other.report(again).accepted
    other.drain()
    done = cluster.wait_job(job["id"], 30)
    assert done["status"] == "done"
    m = cluster.metrics()
    assert m["snell_results_stale_dropped_total"] == 1 and m["snell_tasks_reclaimed_total"] == 1
    assert set(cluster.exr(job["id"], "pt")["samples"].ravel()) == {7.0}  # counted once
    other.close()


def test_heartbeats_keep_a_lease_past_the_timeout(cluster, client):
    submit(cluster)
    held = client.lease()
    other = QueueClient(cluster.coordinator.grpc_address, "py-b")
    seen = []
    for _ in range(int(3 * LEASE_TIMEOUT_S / 0.2)):
        assert client.heartbeat(held).keep_going
        task = other.lease(wait_ms=100)
        if task:
            seen.append(task.lease_id)
        time.sleep(0.1)
    assert held.lease_id not in seen
    assert client.report(held).accepted
    other.close()


def test_a_duplicate_report_is_dropped_and_every_sample_counts_once(cluster, client):
    job = submit(cluster, job_body(spp=31))
    task = client.lease()
    assert client.report(task, 0.25).accepted
    assert not client.report(task, 0.25).accepted  # a retried Report after a lost reply
    client.drain(0.25)
    assert cluster.wait_job(job["id"], 30)["status"] == "done"
    image = cluster.exr(job["id"], "pt")
    assert set(image["samples"].ravel()) == {31.0}
    assert set(image["rgb"].ravel()) == {0.25}
    assert cluster.metrics()["snell_results_stale_dropped_total"] == 1


def test_every_tiles_pass_k_is_leased_before_any_tiles_pass_k_plus_1(cluster, client):
    job = submit(cluster, job_body(spp=63))  # passes of 1, 2, 4, 8, 16, 32 spp
    tasks = client.drain()
    passes = [getattr(t, "pass") for t in tasks]
    assert passes == sorted(passes) and passes == [k for k in range(6) for _ in range(4)]
    assert [(t.first, t.count) for t in tasks[::4]] == [(0, 1), (1, 2), (3, 4), (7, 8), (15, 16), (31, 32)]
    done = cluster.wait_job(job["id"], 30)["renders"][0]
    assert (done["passes_done"], done["samples"]) == (6, 63)
    history = httpx.get(f"{cluster.url}/api/v1/jobs/{job['id']}/renders/pt/history", headers=cluster.headers()).json()["points"]
    assert [p["samples"] for p in history] == [1, 3, 7, 15, 31, 63]


def test_jobs_interleave_pass_windows(cluster, client):
    a, b = submit(cluster, job_body(spp=63)), submit(cluster, job_body(spp=63))
    order = [t.job_id for t in client.drain()]
    # a's third pass is queued when its first completes: after b's first two passes
    assert order.index(b["id"]) < 8 + 4 and order.index(b["id"]) < len(order) - order[::-1].index(a["id"]) - 1
    assert {cluster.wait_job(j["id"], 30)["status"] for j in (a, b)} == {"done"}


def test_release_hands_a_lease_back_at_once_without_costing_a_try(cluster, client):
    job = submit(cluster)
    task = client.lease()
    for attempt in range(1, 6):  # more hand-backs than max_tries (3)
        assert task.attempt == attempt
        client.release(task)
        task = client.lease(wait_ms=200)  # claimable at once, not after the timeout
    assert cluster.job(job["id"])["status"] == "running"
    assert client.report(task).accepted


def test_a_task_lost_max_tries_times_fails_its_job(cluster, client):
    job = submit(cluster)
    for _ in range(3):
        assert client.lease() is not None
        time.sleep(LEASE_TIMEOUT_S + 0.1)
    client.lease(wait_ms=200)  # finds the third loss: out of tries
    failed = cluster.wait_job(job["id"], 10)
    assert failed["status"] == "failed" and "lost 3 times" in failed["error"]["message"]


def test_a_transient_failure_requeues_the_task_and_costs_a_try(cluster, client):
    submit(cluster)
    task = client.lease()
    client.fail(task, "", "out of memory", transient=True)
    again = client.lease(wait_ms=200)
    assert (again.lease_id, again.attempt) == (task.lease_id, 2)


def test_fail_fails_only_its_job_with_the_field_made_relative_to_the_request(cluster, client):
    bad, good = submit(cluster), submit(cluster)
    task = client.lease()
    assert task.job_id == bad["id"]
    client.fail(task, "shapes[0].mesh.indices[2]", "vertex 9 does not exist")
    failed = cluster.job(bad["id"])
    assert failed["status"] == "failed"
    assert failed["error"] == {"field": "scene.shapes[0].mesh.indices[2]", "message": "vertex 9 does not exist"}
    r = cluster.redis.client()
    assert r.hlen(keys.job_entries(bad["id"])) == 0
    assert all(f[b"job"].decode() != bad["id"] for _, f in r.xrange(keys.TASKS))
    assert {t.job_id for t in client.drain()} == {good["id"]}
    assert cluster.wait_job(good["id"], 30)["status"] == "done"


def test_params_errors_from_the_worker_name_the_render(cluster, client):
    body = job_body()
    body["renders"].append({"name": "second", "integrator": "pt", "spp": 3})
    job = submit(cluster, body)
    task = next(t for t in iter(client.lease, None) if t.render_name == "second")
    client.fail(task, "params.split", "must be <= 1024")
    assert cluster.job(job["id"])["error"]["field"] == "renders[1].params.split"


def test_cancel_drops_queued_tasks_and_stops_leases(cluster, client):
    job = submit(cluster, job_body(spp=255))
    held = client.lease()
    r = cluster.redis.client()
    leases_before = int(r.hget(keys.job(job["id"]), "leases"))
    cancelled = httpx.delete(f"{cluster.url}/api/v1/jobs/{job['id']}", headers=cluster.headers()).json()
    assert cancelled["status"] == "cancelled"
    assert not client.heartbeat(held).keep_going
    assert client.lease(wait_ms=300) is None
    assert not client.report(held).accepted
    assert int(r.hget(keys.job(job["id"]), "leases")) == leases_before
    assert r.xlen(keys.TASKS) == 0 and r.hlen(keys.job_entries(job["id"])) == 0
    m = cluster.metrics()
    assert m["snell_tasks_queued"] == 0 and m["snell_tasks_leased"] == 0 and m["snell_tasks_dropped_total"] == 8


def test_any_coordinator_takes_any_call(cluster, client):
    second = cluster.add_coordinator(lease_timeout_s=LEASE_TIMEOUT_S, heartbeat_ms=200)
    job = submit(cluster)
    there = QueueClient(second.grpc_address, "py-b")
    task = client.lease()
    assert there.heartbeat(task).keep_going
    assert there.report(task).accepted
    there.drain()
    assert cluster.wait_job(job["id"], 30, url=second.url)["status"] == "done"
    there.close()


def test_concurrent_reports_of_one_render_all_commit(cluster):
    """Eight clients race on one render's hashes: optimistic transactions retry, none is lost."""
    job = submit(cluster, job_body(spp=127))
    clients = [QueueClient(cluster.coordinator.grpc_address, f"py-{i}") for i in range(8)]
    threads = [threading.Thread(target=c.drain, kwargs={"wait_ms": 500}) for c in clients]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert cluster.wait_job(job["id"], 30)["status"] == "done"
    assert set(cluster.exr(job["id"], "pt")["samples"].ravel()) == {127.0}
    for c in clients:
        c.close()
