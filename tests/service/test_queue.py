"""Queue logic against a real redis-server and a real coordinator, over real gRPC.
A small Python client plays the worker, reporting a constant value, so these
tests need no renderer and check only leasing, reclaiming and committing."""
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import grpc
import httpx
import numpy as np
import pytest
import queue_pb2
from cluster import Process, wait_until
from queue_client import QueueClient, code_of

from snell_service.queue import keys, workers

LEASE_TIMEOUT_S = 1.0
SCENE = {"camera": {"width": 64, "height": 64}, "shapes": [{"sphere": {"radius": 1}}]}


def job_body(spp: int = 7, **kw) -> dict:
    return {"scene": SCENE, "renders": [{"name": "pt", "integrator": "pt", "spp": spp}], "tile_size": 32, **kw}


@pytest.fixture
def cluster(make_cluster):
    return make_cluster(lease_timeout_s=LEASE_TIMEOUT_S, heartbeat_ms=200, max_tries=3)


def worker(cluster, name: str, coordinator=None) -> QueueClient:
    """A stand-in worker with the cluster's worker token."""
    return QueueClient((coordinator or cluster.coordinator).grpc_address, name, token=cluster.tokens["worker"])


@pytest.fixture
def client(cluster):
    c = worker(cluster, "py-a")
    yield c
    c.close()


def task_of(task) -> str:
    """The task a lease is of (a lease id is new on every delivery)."""
    return keys.parse_lease_id(task.lease_id)[0].id


def queued_streams(r, job_id: str) -> list:
    """The job's pass streams still in Redis."""
    return [k for k in r.scan_iter(match=keys.pass_stream(job_id, "*", "*")) if r.type(k) == b"stream"]


def submit(cluster, body=None) -> dict:
    r = cluster.submit(body or job_body())
    assert r.status_code == 201, r.text
    return r.json()


def test_a_lease_not_heartbeated_is_reclaimed_with_the_next_attempt_and_the_late_result_dropped(cluster, client):
    job = submit(cluster)
    first = client.lease()
    assert first.attempt == 1
    other = worker(cluster, "py-b")
    time.sleep(LEASE_TIMEOUT_S + 0.2)
    again = other.lease()
    assert (task_of(again), again.attempt) == (task_of(first), 2)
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
    other = worker(cluster, "py-b")
    seen = []
    for _ in range(int(3 * LEASE_TIMEOUT_S / 0.2)):
        assert client.heartbeat(held).keep_going
        task = other.lease(wait_ms=100)
        if task:
            seen.append(task_of(task))
        time.sleep(0.1)
    assert task_of(held) not in seen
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
    history = httpx.get(f"{cluster.url}/api/v1/jobs/{job['id']}/renders/pt/history",
                        headers=cluster.headers()).json()["points"]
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


def test_a_lease_granted_to_a_call_its_worker_cancelled_is_handed_back_at_once(make_cluster):
    """A worker told to stop cancels its Lease call in flight. Here the call is cancelled
    while its lease script waits on a paused Redis (CLIENT PAUSE WRITE): the script still
    runs once Redis resumes and grants the task, which never reaches the worker; the
    coordinator hands it back (free of a try) instead of leaving it to the lease timeout
    (10 s here)."""
    cluster = make_cluster(lease_timeout_s=10.0)
    job = submit(cluster)
    gone, other = worker(cluster, "py-gone"), worker(cluster, "py-next")
    r = cluster.redis.client()

    def scripts_waiting() -> set:
        return {c["id"] for c in r.client_list() if c["cmd"] == "evalsha" and "b" in c["flags"]}
    r.execute_command("CLIENT", "PAUSE", 30_000, "WRITE")
    try:
        time.sleep(0.2)
        before = scripts_waiting()  # the coordinator's own background scripts, if any
        call = gone.stub.Lease.future(queue_pb2.LeaseRequest(worker=gone.me, wait_ms=0, max_tasks=1),
                                      timeout=30, metadata=gone.metadata)
        wait_until(lambda: scripts_waiting() - before, 20, "the lease script to wait on the paused Redis")
        assert call.cancel()
        # The cancel must reach the coordinator while the script still waits: unpaused at
        # once, the script could end first on a loaded machine, the handler return, and the
        # lease go out to a call already gone (the lease-timeout window, not this one):
        # failed 3 of 8 runs at load 5-10. The coordinator's loop is idle meanwhile.
        time.sleep(1.0)
    finally:
        r.execute_command("CLIENT", "UNPAUSE")
    wait_until(lambda: cluster.metrics()["snell_tasks_unsent_total"] == 1, 10, "the unsent lease to be handed back")
    started = time.monotonic()
    again = other.lease(wait_ms=2000)
    assert again is not None and again.attempt == 2  # the cancelled call's attempt 1, then this one
    assert time.monotonic() - started < 2
    m = cluster.metrics()
    assert m["snell_tasks_reclaimed_total"] == 0 and m["snell_tasks_leased_total"] == 2
    assert other.report(again).accepted
    other.drain()
    assert cluster.wait_job(job["id"], 30)["status"] == "done"
    gone.close(), other.close()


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
    assert (task_of(again), again.attempt) == (task_of(task), 2)


def test_fail_fails_only_its_job_with_the_field_made_relative_to_the_request(cluster, client):
    bad, good = submit(cluster), submit(cluster)
    task = client.lease()
    assert task.job_id == bad["id"]
    client.fail(task, "shapes[0].mesh.indices[2]", "vertex 9 does not exist")
    failed = cluster.job(bad["id"])
    assert failed["status"] == "failed"
    assert failed["error"] == {"field": "scene.shapes[0].mesh.indices[2]", "message": "vertex 9 does not exist"}
    r = cluster.redis.client()
    assert queued_streams(r, bad["id"]) == [] and r.scard(keys.job_leases(bad["id"])) == 0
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
    assert queued_streams(r, job["id"]) == [] and r.scard(keys.job_leases(job["id"])) == 0
    m = cluster.metrics()
    assert m["snell_tasks_queued"] == 0 and m["snell_tasks_leased"] == 0 and m["snell_tasks_dropped_total"] == 8


def test_any_coordinator_takes_any_call(cluster, client):
    second = cluster.add_coordinator(lease_timeout_s=LEASE_TIMEOUT_S, heartbeat_ms=200)
    job = submit(cluster)
    there = worker(cluster, "py-a", second)  # the same worker, through the other coordinator
    task = client.lease()
    assert there.heartbeat(task).keep_going
    assert there.report(task).accepted
    there.drain()
    assert cluster.wait_job(job["id"], 30, url=second.url)["status"] == "done"
    there.close()


def test_concurrent_reports_of_one_render_all_commit(cluster):
    """Eight clients race on one render's hashes: every commit is one script, none is lost."""
    job = submit(cluster, job_body(spp=127))
    clients = [worker(cluster, f"py-{i}") for i in range(8)]
    # Futures, not bare threads: an assertion or an RPC error inside a drain is
    # raised here by result(), and a drain that hangs fails the test by its timeout.
    with ThreadPoolExecutor(len(clients)) as pool:
        drained = [pool.submit(c.drain, wait_ms=500) for c in clients]
        done_tasks = [t for f in drained for t in f.result(timeout=60)]
    assert len(done_tasks) == len({task_of(t) for t in done_tasks})  # no task committed twice
    assert cluster.wait_job(job["id"], 30)["status"] == "done"
    assert set(cluster.exr(job["id"], "pt")["samples"].ravel()) == {127.0}
    for c in clients:
        c.close()


def test_two_coordinators_racing_to_reclaim_one_lease_give_it_to_exactly_one_worker(make_cluster):
    """A lapsed lease is reclaimed inside the Lease script (queue/lua.py: the
    deadline zset, XCLAIM, the next attempt and a new deadline, in one script), so
    two workers asking through two coordinators at the same instant cannot both
    get it: one gets attempt 2, the other nothing (the job has no other task).
    ROUNDS rounds, each started from a barrier so that the calls overlap.
    Shown to fail: with grant()'s `ZADD K_LEASES now + LEASE_MS` skipped for a
    reclaim in lua.py (the lapsed deadline left in place), both racers got the
    task (attempts 2 and 3) in the first round."""
    # The winner does not heartbeat: the timeout outlasts the loser's 100 ms wait by far,
    # so the loser cannot come back to find the winner's lease lapsed in turn.
    timeout_s = 1.5
    cluster = make_cluster(lease_timeout_s=timeout_s, heartbeat_ms=100)
    second = cluster.add_coordinator(lease_timeout_s=timeout_s, heartbeat_ms=100)
    holder = worker(cluster, "race-holder")
    racers = [worker(cluster, "race-a"), worker(cluster, "race-b", second)]
    one_task = {"scene": SCENE, "renders": [{"name": "pt", "integrator": "pt", "spp": 1}], "tile_size": 64}
    rounds = 5
    barrier = threading.Barrier(len(racers))

    def race(c: QueueClient) -> list:
        barrier.wait(10)
        return c.lease_many(1, wait_ms=100)

    with ThreadPoolExecutor(len(racers)) as pool:
        for _ in range(rounds):
            job = submit(cluster, one_task)
            lapsed = holder.lease()
            time.sleep(timeout_s + 0.2)  # past the lease timeout, never heartbeated
            got = [f.result(timeout=30) for f in [pool.submit(race, c) for c in racers]]
            winners = [(c, tasks[0]) for c, tasks in zip(racers, got) if tasks]
            assert len(winners) == 1, f"{len(winners)} workers got the reclaimed task"
            c, task = winners[0]
            assert (task_of(task), task.attempt) == (task_of(lapsed), 2)
            assert c.report(task).accepted and not holder.report(lapsed).accepted
            assert cluster.wait_job(job["id"], 30)["status"] == "done"
    m = cluster.metrics()
    assert m["snell_tasks_reclaimed_total"] == rounds and m["snell_results_stale_dropped_total"] == rounds
    for c in [holder, *racers]:
        c.close()


# --- batched leases, pass affinity, merging order -------------------------------------------------------

def pm_body(passes: int, size: int = 64, tile: int = 32, photons: int = 1000) -> dict:
    return {"scene": {**SCENE, "camera": {"width": size, "height": size}},
            "renders": [{"name": "pm", "integrator": "pm", "passes": passes,
                         "params": {"photons_per_pass": photons}}], "tile_size": tile}


def test_a_batched_lease_hands_out_up_to_max_tasks_and_heartbeats_keep_them_all(make_cluster):
    cluster = make_cluster(lease_timeout_s=LEASE_TIMEOUT_S, heartbeat_ms=200, lease_batch_max=3)
    job = submit(cluster, job_body(spp=7))  # 4 tiles, passes of 1, 2 and 4 spp, 2 passes queued
    a, b = worker(cluster, "batch-a"), worker(cluster, "batch-b")
    batch = a.lease_many(max_tasks=10)
    assert len(batch) == 3 and len({task_of(t) for t in batch}) == 3  # capped by lease_batch_max
    assert [getattr(t, "pass") for t in batch] == [0, 0, 0] and {t.attempt for t in batch} == {1}
    for _ in range(int(2.5 * LEASE_TIMEOUT_S / 0.2)):  # heartbeats of the whole batch keep it past the timeout
        assert all(s.keep_going for s in a.heartbeat_all(batch))
        for t in b.lease_many(2, wait_ms=100):
            assert task_of(t) not in {task_of(x) for x in batch}
            assert b.report(t).accepted
        time.sleep(0.1)
    assert all(a.report(t).accepted for t in batch)
    a.drain(max_tasks=3)
    b.drain(max_tasks=3)
    assert cluster.wait_job(job["id"], 30)["status"] == "done"
    assert set(cluster.exr(job["id"], "pt")["samples"].ravel()) == {7.0}
    a.close()
    b.close()


def test_heartbeat_answers_each_lease_in_order_with_its_reason(cluster, client):
    job = submit(cluster)
    held, done, lost = client.lease_many(3)
    assert client.report(done).accepted
    time.sleep(LEASE_TIMEOUT_S + 0.2)
    other = worker(cluster, "py-b")
    stolen = other.lease_many(3)
    assert {task_of(t) for t in stolen} >= {task_of(lost)}  # held and lost expired too: both reclaimed
    forged_task = queue_pb2.TileTask()
    forged_task.CopyFrom(held)
    forged_task.lease_id = keys.lease_id(task_of(held), "f" * 32)
    states = client.heartbeat_all([lost, done, forged_task])
    assert [s.keep_going for s in states] == [False, False, False]
    assert states[0].reason.startswith("lease lost: attempt 2") and states[1].reason.startswith("done")
    assert states[2].reason.startswith("lease lost")
    assert [s.lease_id for s in states] == [lost.lease_id, done.lease_id, forged_task.lease_id]
    httpx.delete(f"{cluster.url}/api/v1/jobs/{job['id']}", headers=cluster.headers())
    assert [s.reason.split(" ")[0] for s in other.heartbeat_all(stolen)] == ["cancelled"] * len(stolen)
    other.close()


def passes_of(tasks) -> set[int]:
    return {getattr(t, "pass") for t in tasks}


def maps_of(tasks) -> list[tuple]:
    """The passes a worker holds the photon maps of, after rendering `tasks`."""
    return [(t.job_id, t.render_name, getattr(t, "pass")) for t in tasks]


def report_pm(c, tasks, built: bool, map_tile_s: float = 0.25, tile_s: float = 0.25) -> None:
    """Report tasks as a pm worker would: the first one built the pass's map (when
    `built`), and took map_tile_s seconds doing it; the others took tile_s. Binary
    fractions, so the coordinator's sums of them and the build cost are exact."""
    for i, t in enumerate(tasks):
        res = c.result(t)
        first = i == 0 and built
        res.stats.photon_maps_built = 1 if first else 0
        res.stats.seconds = map_tile_s if first else tile_s
        assert c.report(t, result=res).accepted


def registered(*clients) -> None:
    """Each stand-in calls once, so the coordinator counts it live."""
    for c in clients:
        c.lease_many(1, wait_ms=10)


def test_photon_mapping_passes_go_to_the_worker_that_holds_their_map(make_cluster):
    """Pass affinity with two workers: each takes a pass of its own and keeps to it;
    a worker with nothing of its own takes a pass nobody builds, and only then
    steals. The window fits the workers (2 passes each), and the photon maps the
    results say were built are counted per render. Every tile takes as long here,
    building or not: a build costs nothing, and stealing half a pass pays."""
    cluster = make_cluster(lease_timeout_s=5.0, heartbeat_ms=200, lease_batch_max=2)
    a, b = worker(cluster, "pm-a"), worker(cluster, "pm-b")
    registered(a, b)  # 2 live workers
    job = submit(cluster, pm_body(passes=6))  # 4 tiles per pass
    r = cluster.redis.client()
    assert int(r.hget(keys.render(job["id"], "pm"), "enqueued")) == 4
    first_a = a.lease_many(2)
    first_b = b.lease_many(2)
    assert passes_of(first_a) == {0} and passes_of(first_b) == {1}
    report_pm(a, first_a, True)
    report_pm(b, first_b, True)
    second_a = a.lease_many(2, photon_maps=maps_of(first_a))
    second_b = b.lease_many(2, photon_maps=maps_of(first_b))
    assert passes_of(second_a) == {0} and passes_of(second_b) == {1}
    report_pm(a, second_a, False)  # pass 0 complete: pass 4 queued
    report_pm(b, second_b, False)  # pass 1 complete: pass 5 queued
    third_a = a.lease_many(2, photon_maps=maps_of(first_a))  # pass 0 has nothing left: the oldest pass nobody builds
    assert passes_of(third_a) == {2}
    third_b = b.lease_many(2)
    assert passes_of(third_b) == {3}
    report_pm(a, third_a, True)
    report_pm(b, third_b, True)
    own = b.lease_many(2, photon_maps=maps_of(third_b))  # b's pass 3 first
    assert passes_of(own) == {3}
    report_pm(b, own, False)
    for fresh in (4, 5):  # pass 3 has nothing left: the passes nobody builds, each whole
        got = b.lease_many(2)
        assert passes_of(got) == {fresh}
        report_pm(b, got, True)
        got = b.lease_many(2)
        assert passes_of(got) == {fresh}
        report_pm(b, got, False)
    stolen = b.lease_many(2)  # only a's pass 2 is left, 2 tiles queued: b steals one rather than wait
    assert passes_of(stolen) == {2} and len(stolen) == 1
    report_pm(b, stolen, True)
    a.drain(max_tasks=2)
    b.drain(max_tasks=2)
    done = cluster.wait_job(job["id"], 30)
    assert done["status"] == "done"
    render = done["renders"][0]
    assert render["photon_maps_built"] == 7  # a: passes 0 and 2; b: 1, 3, 4, 5 and 2 again (the drain says none)
    assert render["photon_maps_per_pass"] == pytest.approx(7 / 6)
    a.close()
    b.close()


def test_an_idle_photon_mapping_worker_steals_only_as_much_as_ends_the_pass_sooner(make_cluster):
    """A build here takes as long as 5 tiles (tiles that build their map report 0.75 s,
    the others 0.125 s). Stealing s of q queued tiles from k workers that build the pass
    ends it soonest when 5 + s = (q - s) / k: s = (q - 5k) / (k + 1), rounded down, and
    not at all below one tile. The old rule took the fair share, ceil(q / live workers):
    4 of 12 (here 3), and 3 of 9 (here none: 9 tiles left to 2 builders end sooner than
    a third worker's build)."""
    cluster = make_cluster(lease_timeout_s=5.0, heartbeat_ms=200, lease_batch_max=8)
    a, b, c = worker(cluster, "cost-a"), worker(cluster, "cost-b"), worker(cluster, "cost-c")
    registered(a, b, c)  # 3 live workers
    job = submit(cluster, pm_body(passes=2, tile=16))  # 16 tiles per pass, both passes queued
    timed = {"map_tile_s": 0.75, "tile_s": 0.125}
    first_a = a.lease_many(4)
    first_b = b.lease_many(4)
    assert passes_of(first_a) == {0} and passes_of(first_b) == {1}
    report_pm(a, first_a, True, **timed)
    report_pm(b, first_b, True, **timed)
    for want in (8, 4):  # b renders the rest of its pass 1; a still holds 12 tiles of pass 0 queued
        got = b.lease_many(want, photon_maps=maps_of(first_b))
        assert passes_of(got) == {1} and len(got) == want
        report_pm(b, got, False, **timed)
    stolen = b.lease_many(8)  # (12 - 5) / 2: 3 tiles
    assert passes_of(stolen) == {0} and len(stolen) == 3
    report_pm(b, stolen, True, **timed)
    assert c.lease_many(8, wait_ms=100) == []  # (9 - 2 * 5) / 3 < 1: c waits
    a.drain(max_tasks=8)
    b.drain(max_tasks=8)
    done = cluster.wait_job(job["id"], 30)
    assert done["status"] == "done"
    assert done["renders"][0]["photon_maps_built"] == 3  # a: pass 0; b: 1 and 0
    for w in (a, b, c):
        w.close()


def test_workers_that_finish_their_passes_together_each_find_a_fresh_one(make_cluster):
    """A worker leases its next pass right after rendering its last tiles, before
    their results are committed, so the window (which moves on commits) must hold
    two passes per worker: with one spare (2 + 1 passes), the second of two workers
    finishing together found no fresh pass and stole from the spare the first took."""
    cluster = make_cluster(lease_timeout_s=5.0, heartbeat_ms=200, lease_batch_max=4)
    a, b = worker(cluster, "together-a"), worker(cluster, "together-b")
    registered(a, b)
    job = submit(cluster, pm_body(passes=6))  # 4 tiles per pass
    first_a, first_b = a.lease_many(4), b.lease_many(4)
    assert passes_of(first_a) == {0} and passes_of(first_b) == {1}
    # Both rendered their pass; their results are still on their way.
    next_a = a.lease_many(2, photon_maps=maps_of(first_a))
    next_b = b.lease_many(2, photon_maps=maps_of(first_b))
    assert passes_of(next_a) == {2} and passes_of(next_b) == {3}
    for w, tasks in ((a, first_a), (b, first_b), (a, next_a), (b, next_b)):
        report_pm(w, tasks, True)
    a.drain(max_tasks=4)
    b.drain(max_tasks=4)
    assert cluster.wait_job(job["id"], 30)["status"] == "done"
    a.close()
    b.close()


ONE_TILE = {"scene": {**SCENE, "camera": {"width": 16, "height": 16}},
            "renders": [{"name": "pt", "integrator": "pt", "spp": 7}], "tile_size": 16}


def merged_in_both_orders(cluster, w: QueueClient, send) -> dict:
    """The merged sums of a one-tile job whose three passes (values 0.1, 0.2, 0.3) are
    sent by `send(results)` in pass order and in reverse."""
    sums = {}
    for order in ("forward", "reverse"):
        job = submit(cluster, ONE_TILE)
        tasks = w.lease_many(3)
        assert [getattr(t, "pass") for t in tasks] == [0, 1, 2]
        results = []
        for t in (tasks if order == "forward" else tasks[::-1]):
            res = w.result(t)
            res.sum = np.full(3 * 256, (0.1, 0.2, 0.3)[getattr(t, "pass")], "<f8").tobytes()
            results.append(res)
        send(results)
        assert cluster.wait_job(job["id"], 30)["status"] == "done"
        rc, ak = cluster.redis.client(), keys.accumulators(job["id"], "pt")
        acc = rc.hget(ak, keys.parse_acc_state(rc.hget(ak, keys.acc_state_field(0))).acc_field(0))
        sums[order] = np.frombuffer(acc[:24 * 256], "<f8")
    assert sums["forward"][0] == (0.1 + 0.2) + 0.3 != (0.3 + 0.2) + 0.1
    return sums


def test_a_tiles_passes_merge_in_pass_order_whatever_order_they_arrive_in(make_cluster):
    """Double addition is not associative: ((0.1 + 0.2) + 0.3) != (0.3 + 0.2) + 0.1.
    Passes of one tile committed in reverse are merged as if in order, so the
    merged sums equal the in-order ones bit for bit."""
    cluster = make_cluster(lease_timeout_s=5.0, heartbeat_ms=200, pass_window=3)
    w = worker(cluster, "order")

    def one_by_one(results):
        assert all(w.stub.Report(res, timeout=30, metadata=w.metadata).accepted for res in results)
    sums = merged_in_both_orders(cluster, w, one_by_one)
    assert np.array_equal(sums["forward"], sums["reverse"])
    w.close()


# --- cancel, expiry, budgets, outages --------------------------------------------------------------------

def redis_commands(r) -> int:
    return sum(v["calls"] for k, v in r.info("commandstats").items())


def test_cancel_of_a_huge_job_is_a_bounded_amount_of_work(make_cluster):
    """A 4096^2 job of 8 renders has 65536 tasks queued. Cancel is one script whose
    work does not grow with them (measured here in Redis commands, not in time: the
    bench times it), and a heartbeat says 'cancelled' at once."""
    cluster = make_cluster(lease_timeout_s=5.0, heartbeat_ms=200, quota_work=0)  # 1.3e11 pixel-samples: no quota
    big = {"scene": {**SCENE, "camera": {"width": 4096, "height": 4096}}, "tile_size": 64,
           "renders": [{"name": f"r{i}", "integrator": "pt", "spp": 1000} for i in range(8)]}
    job = submit(cluster, big)
    w = worker(cluster, "huge")
    held = w.lease_many(4)
    r = cluster.redis.client()
    assert cluster.metrics()["snell_tasks_queued"] == 8 * 2 * 4096 - 4
    before = redis_commands(r)
    cancelled = httpx.delete(f"{cluster.url}/api/v1/jobs/{job['id']}", headers=cluster.headers(), timeout=30)
    assert cancelled.json()["status"] == "cancelled"
    assert redis_commands(r) - before < 300  # 65536 tasks: it is not per task
    assert all(s.reason.startswith("cancelled") and not s.keep_going for s in w.heartbeat_all(held))
    assert not w.report(held[0]).accepted
    assert queued_streams(r, job["id"]) == [] and w.lease_many(4, wait_ms=100) == []
    m = cluster.metrics()
    assert m["snell_tasks_queued"] == 0 and m["snell_tasks_leased"] == 0
    assert m["snell_tasks_dropped_total"] == 8 * 2 * 4096
    w.close()


def test_scenes_and_blobs_live_as_long_as_the_longest_lived_job_that_uses_them(make_cluster):
    cluster = make_cluster(lease_timeout_s=5.0, heartbeat_ms=200, job_retention_s=600, blob_unreferenced_ttl_s=60)
    r = cluster.redis.client()
    obj = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"
    sha = httpx.post(f"{cluster.url}/api/v1/blobs", content=obj, headers=cluster.headers()).json()["sha256"]
    assert 0 < r.ttl(keys.blob(sha)) <= 60  # uploaded, used by no job: it expires
    mesh = {**job_body(spp=3), "scene": {**SCENE, "shapes": [{"mesh": {"blob": sha}}]}}
    first, second = submit(cluster, mesh), submit(cluster, mesh)
    scene_id = r.hget(keys.job(first["id"]), "scene_id").decode()
    assert r.ttl(keys.blob(sha)) == -1 and r.ttl(keys.scene(scene_id)) == -1  # in use: kept
    httpx.delete(f"{cluster.url}/api/v1/jobs/{first['id']}", headers=cluster.headers())
    assert r.ttl(keys.blob(sha)) == -1 and r.ttl(keys.scene(scene_id)) == -1  # the second still uses them
    assert 0 < r.ttl(keys.job(first["id"])) <= 600
    httpx.delete(f"{cluster.url}/api/v1/jobs/{second['id']}", headers=cluster.headers())
    assert 590 < r.ttl(keys.blob(sha)) <= 600 and 590 < r.ttl(keys.scene(scene_id)) <= 600
    httpx.post(f"{cluster.url}/api/v1/blobs", content=obj, headers=cluster.headers())
    assert r.ttl(keys.blob(sha)) > 590  # uploading it again never shortens its life
    missing = {**mesh, "scene": {**SCENE, "shapes": [{"mesh": {"blob": "e" * 64}}]}}
    refused = cluster.submit(missing)
    assert refused.status_code == 422 and refused.json()["detail"]["field"] == "scene.shapes[0].mesh.blob"


def test_a_photon_map_no_registered_worker_can_hold_is_refused_at_submit(make_cluster):
    cluster = make_cluster(lease_timeout_s=5.0, heartbeat_ms=200)
    small = QueueClient(cluster.coordinator.grpc_address, "small", token=cluster.tokens["worker"],
                        memory_budget_bytes=64 << 20)
    large = QueueClient(cluster.coordinator.grpc_address, "large", token=cluster.tokens["worker"],
                        memory_budget_bytes=8 << 30)
    small.lease(wait_ms=10), large.lease(wait_ms=10)
    listed = {w["worker_id"]: w for w in httpx.get(f"{cluster.url}/api/v1/workers",
                                                      headers=cluster.headers("admin")).json()["workers"]}
    assert listed["small"]["memory_budget_bytes"] == 64 << 20 and listed["small"]["rss_bytes"] == 1 << 20
    too_big = workers.PHOTON_MAP_BYTES_PER_PHOTON and (64 << 20) // workers.PHOTON_MAP_BYTES_PER_PHOTON + 1
    body = pm_body(passes=2, photons=too_big)
    body["renders"].insert(0, {"name": "pt", "integrator": "pt", "spp": 1})
    refused = cluster.submit(body)
    assert refused.status_code == 422, refused.text
    assert refused.json()["detail"]["field"] == "renders[1].params.photons_per_pass"
    assert cluster.submit(pm_body(passes=2, photons=too_big - 1)).status_code == 201
    small.close()
    large.close()


def test_a_redis_outage_is_unavailable_and_the_coordinator_comes_back(make_cluster):
    cluster = make_cluster(lease_timeout_s=5.0, heartbeat_ms=200)
    w = worker(cluster, "outage")
    submit(cluster)
    task = w.lease()
    cluster.redis.proc.stop()
    for call in (lambda: w.lease(wait_ms=100), lambda: w.heartbeat(task), lambda: w.report(task),
                 lambda: w.release(task), lambda: w.get_scene(task), lambda: w.fail(task, "", "x")):
        with pytest.raises(grpc.RpcError) as e:
            call()
        assert e.value.code() == grpc.StatusCode.UNAVAILABLE, e.value.details()
    cluster.redis.proc = Process(cluster.redis.proc.name + "-again", cluster.redis.proc.argv, cluster.log_dir)
    wait_until(cluster.redis._pings, 30, "redis to come back")
    job = submit(cluster)  # this Redis kept nothing (no persistence here): a new job goes through
    assert len(w.drain()) == 12  # 4 tiles, passes of 1, 2 and 4 spp
    assert cluster.wait_job(job["id"], 30)["status"] == "done"
    w.close()


def test_load_jobs_reads_any_number_of_jobs_in_two_round_trips(cluster):
    import asyncio

    from redis.asyncio import Redis

    from snell_service.queue import store
    ids = [submit(cluster)["id"] for _ in range(3)] + ["0" * 16]  # the last is gone

    async def load():
        r = Redis.from_url(cluster.redis.url)
        sync = cluster.redis.client()
        sync.config_resetstat()
        jobs = await store.load_jobs(r, ids)
        stats = sync.info("commandstats")
        await r.aclose()
        return jobs, stats["cmdstat_hgetall"]["calls"]
    jobs, commands = asyncio.run(load())
    assert [j.id for j, _ in jobs] == ids[:3] and all([x.name for x in rs] == ["pt"] for _, rs in jobs)
    assert commands == len(ids) + 3  # one HGETALL per job and one per render, in two pipelines


def test_commits_of_one_tile_through_two_coordinators_merge_every_pass(make_cluster):
    """Each coordinator keeps the tile sums it wrote as a hint; when another one wrote
    since, the commit script sees the tile's state moved and the merge is redone."""
    cluster = make_cluster(lease_timeout_s=5.0, heartbeat_ms=200, pass_window=3)
    second = cluster.add_coordinator(lease_timeout_s=5.0, heartbeat_ms=200, pass_window=3)
    one_tile = {"scene": {**SCENE, "camera": {"width": 16, "height": 16}},
                "renders": [{"name": "pt", "integrator": "pt", "spp": 15}], "tile_size": 16}  # passes 1 2 4 8
    a, b = worker(cluster, "two-a"), worker(cluster, "two-a", second)  # one worker, both coordinators
    job = submit(cluster, one_tile)
    tasks = a.lease_many(3)
    assert a.report(tasks[0], 0.5).accepted   # via the first: it caches the tile
    assert b.report(tasks[1], 0.5).accepted   # via the second
    assert a.report(tasks[2], 0.5).accepted   # the first's hint is stale now
    last = a.lease_many(1)
    assert a.report(last[0], 0.5).accepted
    assert cluster.wait_job(job["id"], 30)["status"] == "done"
    image = cluster.exr(job["id"], "pt")
    assert set(image["samples"].ravel()) == {15.0} and set(image["rgb"].ravel()) == {0.5}
    a.close()
    b.close()


def test_a_batch_is_at_most_a_fair_share_of_what_is_left(make_cluster):
    """At the end of a job a worker must not sit on tasks another could render: a batch
    is at most ceil(queued / live workers), however many the worker asks for."""
    cluster = make_cluster(lease_timeout_s=5.0, heartbeat_ms=200, lease_batch_max=16)
    a, b = worker(cluster, "fair-a"), worker(cluster, "fair-b")
    a.lease_many(1, wait_ms=10), b.lease_many(1, wait_ms=10)  # both live
    job = submit(cluster, {**job_body(spp=1)})  # 4 tiles, one pass
    first = a.lease_many(16)    # 4 queued, 2 live: 2
    second = b.lease_many(16)   # 2 queued: 1
    second += b.lease_many(16)  # 1 queued: 1
    assert (len(first), len(second)) == (2, 2)
    for c, tasks in ((a, first), (b, second)):
        assert all(c.report(t).accepted for t in tasks)
    assert cluster.wait_job(job["id"], 30)["status"] == "done"
    a.close()
    b.close()


# --- batched commits ---------------------------------------------------------------------------------------

def scripts_run(r) -> int:
    stats = r.info("commandstats")
    return sum(stats.get(f"cmdstat_{c}", {}).get("calls", 0) for c in ("eval", "evalsha"))


def test_a_report_many_of_distinct_tiles_commits_in_one_script_call(cluster, client):
    """The results of one ReportMany go to Redis in one commit script (one round trip),
    each fenced on its own: one posing as a later attempt is refused alone."""
    job = submit(cluster)  # 4 tiles, pass 0 first
    r = cluster.redis.client()
    tasks = client.lease_many(4)
    assert len({task_of(t) for t in tasks}) == 4
    assert client.report(tasks[0]).accepted  # the script is loaded now
    before = scripts_run(r)
    posing = client.result(tasks[3], attempt=tasks[3].attempt + 1)
    replies = client.report_many([client.result(t) for t in tasks[1:3]] + [posing])
    assert scripts_run(r) - before == 1
    assert [x.accepted for x in replies] == [True, True, False] and replies[2].code == grpc.StatusCode.PERMISSION_DENIED.value[0]
    assert client.report(tasks[3]).accepted
    client.drain(max_tasks=4)
    assert cluster.wait_job(job["id"], 30)["status"] == "done"
    image = cluster.exr(job["id"], "pt")
    assert set(image["rgb"].ravel()) == {0.5} and set(image["samples"].ravel()) == {7.0}


def test_passes_of_one_tile_in_one_report_many_merge_in_pass_order(make_cluster):
    """Results of one tile in one call are committed one after the other, each merge
    starting from the tile the one before wrote: in reverse pass order, the merged sums
    equal the in-order ones bit for bit, as with separate Reports."""
    cluster = make_cluster(lease_timeout_s=5.0, heartbeat_ms=200, pass_window=3)
    w = worker(cluster, "order-many")

    def in_one_call(results):
        assert [x.accepted for x in w.report_many(results)] == [True] * 3
    sums = merged_in_both_orders(cluster, w, in_one_call)
    assert np.array_equal(sums["forward"], sums["reverse"])
    w.close()


def test_large_results_are_checked_and_merged_alone_and_in_a_report_many(make_cluster):
    """A 64^2 tile's result (278 KB, its sums packed straight into the stored layout,
    commit.summed): the checks refuse a short one, and what is merged is what was
    sent, alone and in a ReportMany."""
    cluster = make_cluster(lease_timeout_s=5.0, heartbeat_ms=200)
    body = {"scene": SCENE, "renders": [{"name": "pt", "integrator": "pt", "spp": 3}], "tile_size": 64}  # passes 1, 2
    w = worker(cluster, "large")
    job = submit(cluster, body)
    first = w.lease()
    assert w.result(first).ByteSize() > 256 << 10
    short = w.result(first)
    short.replica_sum = short.replica_sum[:-8]
    assert code_of(lambda: w.report(first, result=short)) == grpc.StatusCode.INVALID_ARGUMENT
    assert w.report(first, 0.25).accepted
    second = w.lease(wait_ms=2000)
    assert [x.accepted for x in w.report_many([w.result(second, 0.25)])] == [True]
    assert cluster.wait_job(job["id"], 30)["status"] == "done"
    image = cluster.exr(job["id"], "pt")
    assert set(image["rgb"].ravel()) == {0.25} and set(image["samples"].ravel()) == {3.0}
    w.close()


def test_results_leave_no_blob_behind_but_the_ones_their_tiles_states_name(make_cluster):
    """Every result's sums are staged under a field of their own before the commit script
    runs (queue/commit.py, staged_commit), which adopts them or deletes them: after stale,
    duplicate, forged and out-of-order results, each tile's hash holds only its state,
    the merged sums that state names, and no delta."""
    cluster = make_cluster(lease_timeout_s=LEASE_TIMEOUT_S, heartbeat_ms=200, pass_window=3)
    w, other = worker(cluster, "stage-a"), worker(cluster, "stage-b")
    job = submit(cluster)  # 4 tiles, passes of 1, 2 and 4 spp
    first = w.lease()
    time.sleep(LEASE_TIMEOUT_S + 0.2)
    again = other.lease()
    assert not w.report(first).accepted  # stale: reclaimed meanwhile
    assert other.report(again).accepted and not other.report(again).accepted  # and a duplicate
    tasks = other.lease_many(16)
    forged = other.result(tasks[0], attempt=tasks[0].attempt + 1)
    assert not other.report_many([forged])[0].accepted
    later_first = sorted(tasks, key=lambda t: -getattr(t, "pass"))  # deltas, then the passes they wait for
    assert all(x.accepted for x in other.report_many([other.result(t) for t in later_first[:8]]))
    for t in later_first[8:]:
        assert other.report(t).accepted
    other.drain(max_tasks=16)
    assert cluster.wait_job(job["id"], 30)["status"] == "done"
    rc, ak = cluster.redis.client(), keys.accumulators(job["id"], "pt")
    fields = {f.decode() for f in rc.hkeys(ak)}
    states = {t: keys.parse_acc_state(rc.hget(ak, keys.acc_state_field(t))) for t in range(4)}
    assert all(st.next_pass == 3 and not st.pending for st in states.values())
    assert fields == {keys.acc_state_field(t) for t in range(4)} | {st.acc_field(t) for t, st in states.items()}
    image = cluster.exr(job["id"], "pt")
    assert set(image["rgb"].ravel()) == {0.5} and set(image["samples"].ravel()) == {7.0}
    w.close()
    other.close()


def test_a_staged_blob_lost_before_its_script_is_a_conflict_and_merged_again(cluster, client):
    """The commit script adopts a staged blob only if it is there: the script run alone,
    as if Redis had lost the HSET before it (a restart between the two), answers
    'conflict' and changes nothing; the result committed again is merged from Redis."""
    import asyncio

    import redis.asyncio
    from snell_service.core.config import Settings
    from snell_service.proto import queue_pb2 as service_pb2
    from snell_service.queue import commit, lua
    from snell_service.queue.lease import Caller

    job = submit(cluster)
    task = client.lease()
    res = service_pb2.TileResult.FromString(client.result(task, 0.25).SerializeToString())
    s = Settings(redis_url=cluster.redis.url, lease_timeout_s=LEASE_TIMEOUT_S, max_tries=3)
    caller = Caller("worker", res.worker_id)
    rc = cluster.redis.client()

    async def go():
        r = redis.asyncio.from_url(cluster.redis.url)
        try:
            e = await commit.prepare(r, 0, caller, res)
            e.merge = await commit.merge(r, e.ref, e.result, e.pixels)
            before = rc.hgetall(keys.accumulators(job["id"], "pt"))
            ((status, _),) = await lua.commit(r, s, 1, *e.args())
            assert status == b"conflict"
            assert rc.hgetall(keys.accumulators(job["id"], "pt")) == before
            return await commit.report_many(r, s, [(caller, res)])
        finally:
            await r.aclose()
    assert asyncio.run(go()) == [(True, "")]
    client.drain(0.25)
    assert cluster.wait_job(job["id"], 30)["status"] == "done"
    image = cluster.exr(job["id"], "pt")
    assert set(image["rgb"].ravel()) == {0.25} and set(image["samples"].ravel()) == {7.0}



def test_a_staged_commit_after_redis_forgot_its_scripts_still_commits(cluster, client):
    """After a Redis restart its script cache is empty: the staged blob's HSET has gone
    through when the script's EVALSHA answers NOSCRIPT, and the script run again by its
    source adopts it."""
    job = submit(cluster)  # tiles of 32x32: 71 KB of sums, staged (commit.STAGE_BYTES)
    task = client.lease()
    assert client.result(task).ByteSize() >= 64 << 10
    r = cluster.redis.client()
    r.script_flush()
    assert client.report(task, 0.25).accepted
    ak, tile = keys.accumulators(job["id"], "pt"), keys.parse_lease_id(task.lease_id)[0].tile
    state = keys.parse_acc_state(r.hget(ak, keys.acc_state_field(tile)))
    assert state.next_pass == 1 and r.hexists(ak, state.acc_field(tile))  # adopted
    assert {f.decode() for f in r.hkeys(ak)} == {keys.acc_state_field(tile), state.acc_field(tile)}
    client.drain(0.25)
    assert cluster.wait_job(job["id"], 30)["status"] == "done"
    image = cluster.exr(job["id"], "pt")
    assert set(image["rgb"].ravel()) == {0.25} and set(image["samples"].ravel()) == {7.0}


def test_a_blob_a_killed_coordinator_staged_goes_when_its_job_expires(make_cluster):
    """A coordinator killed between its staged HSET and the commit script leaves a blob
    that no state names: it is never read, the job's image is right without it, and it
    expires with the job's keys (job_retention_s)."""
    cluster = make_cluster(lease_timeout_s=LEASE_TIMEOUT_S, heartbeat_ms=200, job_retention_s=2)
    w = worker(cluster, "orphan")
    job = submit(cluster)
    r, ak = cluster.redis.client(), keys.accumulators(job["id"], "pt")
    orphan = keys.acc_field(0, keys.new_version())
    r.hset(ak, orphan, np.full(71 << 7, 9.0).tobytes())  # as a killed coordinator leaves it
    w.drain(0.25, max_tasks=16)
    assert cluster.wait_job(job["id"], 30)["status"] == "done"
    image = cluster.exr(job["id"], "pt")
    assert set(image["rgb"].ravel()) == {0.25} and set(image["samples"].ravel()) == {7.0}
    assert r.hexists(ak, orphan) and 0 < r.ttl(ak) <= 2
    wait_until(lambda: not r.exists(ak), 10, "the job's accumulators to expire")
    w.close()

