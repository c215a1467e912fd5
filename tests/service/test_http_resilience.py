"""The coordinator under a Redis outage, quiet event streams, and load: real
redis-server (with AOF), coordinators and workers. Bounded in count and time;
nothing here is timed, only counted."""
import asyncio
import select
import socket
import threading
import time

import httpx
import pytest

from cluster import wait_until
from test_http_auth import JOB, MATRIX

SMALL = {"scene": {"camera": {"width": 8, "height": 8},
                   "shapes": [{"sphere": {"radius": 1}, "emission": {"radiance": [1, 1, 1]}}]},
         "renders": [{"name": "pt", "integrator": "pt", "spp": 1}], "tile_size": 8}


def submit(cluster, job=JOB, who="alice") -> dict:
    r = httpx.post(f"{cluster.url}/api/v1/jobs", json=job, headers=cluster.headers(who), timeout=30)
    assert r.status_code == 201, r.text
    return r.json()


def read_stream(cluster, job_id: str, out: list, who="alice") -> None:
    """Every line of the job's event stream until it ends (appended to `out`)."""
    with httpx.stream("GET", f"{cluster.url}/api/v1/jobs/{job_id}/events", headers=cluster.headers(who),
                      timeout=httpx.Timeout(60, connect=10)) as r:
        out.append(("status", r.status_code))
        for line in r.iter_lines():
            out.append(("line", line))


def test_a_redis_crash_is_ridden_out_and_loses_no_accepted_job(make_cluster):
    cluster = make_cluster(redis={"appendonly": True})
    jobs = [submit(cluster)["id"], submit(cluster)["id"]]
    lines: list = []
    streaming = threading.Thread(target=read_stream, args=(cluster, jobs[0], lines), daemon=True)
    streaming.start()
    wait_until(lambda: lines, 10, "the event stream to open")

    cluster.redis.proc.kill()  # SIGKILL: what reached Redis's AOF file survives
    streaming.join(30)
    assert not streaming.is_alive() and lines[0] == ("status", 200)  # the stream ended, cleanly
    for method, _route, path, *_ in MATRIX:
        kw = {"json": JOB} if (method, path) == ("POST", "/api/v1/jobs") else {}
        r = httpx.request(method, f"{cluster.url}{path.format(job=jobs[0], spare=jobs[1], blob='0' * 64)}",
                          headers=cluster.headers("admin"), timeout=30, **kw)
        assert r.status_code == 503, (method, path, r.status_code, r.text)
        assert int(r.headers["retry-after"]) >= 1
        if method != "HEAD":
            assert "unavailable" in r.json()["detail"]["message"]
    health = httpx.get(f"{cluster.url}/healthz", timeout=30)
    assert health.status_code == 503 and health.json()["status"] == "unhealthy"

    cluster.redis.start()  # same port and directory: the AOF is read back
    wait_until(lambda: httpx.get(f"{cluster.url}/healthz", timeout=30).status_code == 200, 30, "healthz to recover")
    cluster.add_worker()
    for job_id in jobs:
        assert cluster.wait_job(job_id, 60)["status"] == "done"


def test_an_event_stream_outlives_a_quiet_period(make_cluster):
    """Longer than the 10 s keep-alive (and than redis-py's default 5 s socket
    timeout, which used to cut streams): comments keep it open, then events flow."""
    cluster = make_cluster()
    job = submit(cluster)
    lines: list = []
    streaming = threading.Thread(target=read_stream, args=(cluster, job["id"], lines), daemon=True)
    streaming.start()
    quiet_s = 12.0
    time.sleep(quiet_s)  # nothing renders: the stream is quiet for this long
    assert streaming.is_alive() and ("line", ": keep-alive") in lines
    assert ("line", "event: tile") not in lines
    cluster.add_worker()
    streaming.join(60)
    events = [text for kind, text in lines if kind == "line" and text.startswith("event:")]
    assert events[-1] == "event: end" and "event: tile" in events


POOLS = {"default pools": {}, "a pool of 4": {"redis_pool_http": 4, "redis_pool_timeout_s": 0.2}}


@pytest.mark.parametrize("pools", POOLS.values(), ids=POOLS.keys())
def test_200_concurrent_submits_are_accepted_and_done_or_told_to_wait(make_cluster, pools):
    """One principal, its job quota out of the way. With a small Redis pool and a
    short pool wait some submits find no connection: those must be 429s with
    Retry-After, never a 5xx."""
    cluster = make_cluster(workers=2, quota_jobs=1000, **pools)

    async def one(client: httpx.AsyncClient) -> httpx.Response:
        return await client.post(f"{cluster.url}/api/v1/jobs", json=SMALL, headers=cluster.headers())

    async def all_at_once() -> list[httpx.Response]:
        limits = httpx.Limits(max_connections=200, max_keepalive_connections=0)
        async with httpx.AsyncClient(timeout=120, limits=limits) as client:
            return await asyncio.gather(*(one(client) for _ in range(200)))

    replies = asyncio.run(all_at_once())
    statuses = [r.status_code for r in replies]
    assert set(statuses) <= {201, 429}, sorted(set(statuses))
    assert all(int(r.headers["retry-after"]) >= 1 for r in replies if r.status_code == 429)
    accepted = [r.json()["id"] for r in replies if r.status_code == 201]
    assert accepted
    for job_id in accepted:
        assert cluster.wait_job(job_id, 120)["status"] == "done"
    print(f"\n  200 concurrent submits: {len(accepted)} accepted, {statuses.count(429)} x 429")


def test_100_event_streams_on_one_job(make_cluster):
    cluster = make_cluster()
    job = submit(cluster, {**SMALL, "renders": [{"name": "pt", "integrator": "pt", "spp": 7}]})

    async def follow(client: httpx.AsyncClient) -> list[str]:
        async with client.stream("GET", f"{cluster.url}/api/v1/jobs/{job['id']}/events",
                                 headers=cluster.headers()) as r:
            assert r.status_code == 200
            events = []
            async for line in r.aiter_lines():
                if line.startswith("event:"):
                    events.append(line)
            return events

    async def all_streams() -> list[list[str]]:
        limits = httpx.Limits(max_connections=100)
        async with httpx.AsyncClient(timeout=httpx.Timeout(120, connect=30), limits=limits) as client:
            tasks = [asyncio.create_task(follow(client)) for _ in range(100)]
            await asyncio.sleep(1.0)  # let them open, then render
            cluster.add_worker()
            return await asyncio.gather(*tasks)

    streams = asyncio.run(all_streams())
    tiles = 3  # 1, 2 and 4 spp passes of the one tile (7 spp)
    for events in streams:
        assert events.count("event: tile") == tiles and events[-1] == "event: end", events
    assert cluster.wait_job(job["id"], 10)["status"] == "done"


def inline_mesh_job(triangles: int) -> bytes:
    """A job whose scene holds a mesh inline: JSON proportional to `triangles`."""
    positions = ",".join(f"{i % 97 * 0.01:.4f},{i % 89 * 0.01:.4f},{i % 83 * 0.01:.4f}" for i in range(3 * triangles))
    indices = ",".join(str(i) for i in range(3 * triangles))
    scene = ('{"camera": {"width": 8, "height": 8}, "shapes": [{"mesh": {"positions": [' + positions +
             '], "indices": [' + indices + ']}}]}')
    return ('{"scene": ' + scene + ', "renders": [{"name": "pt", "integrator": "pt", "spp": 1}]}').encode()


def raw_submission(cluster, body: bytes) -> bytes:
    """A POST /api/v1/jobs of `body` as raw bytes, to send on a socket of the test's own
    (so the test can act while the coordinator still works on it)."""
    head = (f"POST /api/v1/jobs HTTP/1.1\r\nHost: 127.0.0.1:{cluster.coordinator.http_port}\r\n"
            f"Authorization: Bearer {cluster.tokens['alice']}\r\nContent-Type: application/json\r\n"
            f"Content-Length: {len(body)}\r\nConnection: close\r\n\r\n").encode()
    return head + body


def parsing_processes(coordinator) -> list:
    """The coordinator's pool processes (psutil), not its multiprocessing resource tracker."""
    return [c for c in coordinator.children() if "spawn_main" in " ".join(c.cmdline())]


def test_healthz_answers_while_a_big_submission_is_parsed(make_cluster):
    """The submission's body is all sent before /healthz is asked; while the
    coordinator parses and checks it (in a parsing process, off its event loop),
    /healthz keeps answering. Counted, not timed."""
    cluster = make_cluster()
    body = inline_mesh_job(200_000)  # about 16 MB of JSON
    with socket.create_connection(("127.0.0.1", cluster.coordinator.http_port), timeout=120) as s:
        s.sendall(raw_submission(cluster, body))
        answered = 0
        with httpx.Client(timeout=30) as probe:
            while not select.select([s], [], [], 0)[0]:  # until the submission's answer begins
                answered += probe.get(f"{cluster.url}/healthz").status_code == 200
        reply = s.recv(65536).decode(errors="replace")
    assert reply.startswith("HTTP/1.1 201"), reply[:500]
    # parsed on the loop, it answers at most a couple of times, after the parse
    assert answered >= 20, f"/healthz answered {answered} times while the submission was parsed"
    print(f"\n  /healthz answered {answered} times while a 16 MB submission was parsed")


def test_a_stopped_coordinator_exits_cleanly_without_waiting_for_a_parse(make_cluster):
    """SIGTERM while a parsing process works on a big submission: the coordinator exits
    with status 0 (a stop asked for, main.exit_after_shutdown), its parsing processes
    end, its log has no "leaked semaphore objects" (atexit ran: before, the process died
    by the signal uvicorn raises again after its shutdown), and the exit does not wait
    for the parse. The parse of this 48 MB body takes about 15 s on the 2-core machines
    CI runs on; the stop must take under 8 s: uvicorn's graceful 2 s, the gRPC server's
    1 s grace and room for a loaded machine (the exit waited for the whole parse before
    Offload.close killed the pool's processes)."""
    import psutil
    cluster = make_cluster()
    cluster.wait_parsers_ready()
    coordinator = psutil.Process(cluster.coordinator.proc.pid)
    pool = parsing_processes(coordinator)
    idle_cpu = sum(p.cpu_times().user for p in pool)
    body = inline_mesh_job(600_000)
    with socket.create_connection(("127.0.0.1", cluster.coordinator.http_port), timeout=120) as s:
        s.sendall(raw_submission(cluster, body))
        wait_until(lambda: sum(p.cpu_times().user for p in pool) > idle_cpu + 0.3, 60, "the parse to begin")
        t0 = time.monotonic()
        code = cluster.coordinator.proc.stop(timeout=30)
        stop_s = time.monotonic() - t0
    gone, alive = psutil.wait_procs(pool, timeout=10)
    log = cluster.coordinator.proc.log_text()
    print(f"\n  stopped in {stop_s:.2f} s mid-parse, exit status {code}")
    assert code == 0, log[-3000:]
    assert not alive and len(gone) == len(pool) >= 1
    assert "leaked semaphore" not in log, log[-3000:]
    assert stop_s < 8, f"the stop took {stop_s:.1f} s: it waited for the parse"
    # Nothing of the interrupted submission was stored: it was never answered 201.
    assert not cluster.redis.client().keys("snell:job:*")


def test_a_parsing_process_that_dies_is_a_503_and_a_new_pool_serves_the_next_request(make_cluster):
    """A parsing process killed (as the kernel's OOM killer would): the next big submission
    gets a 503 saying to try again, the pool is replaced (concurrent.futures ends a broken
    pool's other processes) and the retry is accepted; the coordinator never stops."""
    import psutil
    cluster = make_cluster()
    cluster.wait_parsers_ready()
    coordinator = psutil.Process(cluster.coordinator.proc.pid)
    pool = parsing_processes(coordinator)
    assert len(pool) == 2  # Settings.parse_processes
    pool[0].kill()
    # The other process ends too once the pool has seen the death and marked itself
    # broken (concurrent.futures), so the next request is sure to find it broken.
    gone, alive = psutil.wait_procs(pool, timeout=10)
    assert not alive, "the broken pool's surviving process was left running"
    body = inline_mesh_job(20_000)  # about 1.6 MB: over offload_bytes, so parsed in the pool
    headers = {**cluster.headers("alice"), "content-type": "application/json"}
    refused = httpx.post(f"{cluster.url}/api/v1/jobs", content=body, headers=headers, timeout=60)
    assert refused.status_code == 503 and "try again" in refused.text, refused.text
    accepted = httpx.post(f"{cluster.url}/api/v1/jobs", content=body, headers=headers, timeout=60)
    assert accepted.status_code == 201, accepted.text
    assert cluster.coordinator.proc.alive()
    fresh = parsing_processes(coordinator)
    assert len(fresh) == 2 and not {p.pid for p in fresh} & {p.pid for p in pool}


def test_a_killed_coordinator_leaves_no_parsing_processes(make_cluster):
    """The pool processes that parse big submissions end with their coordinator, even
    on SIGKILL (offload.py sets PR_SET_PDEATHSIG): orphans of killed coordinators once
    filled this machine's memory."""
    import psutil
    cluster = make_cluster()
    coordinator = psutil.Process(cluster.coordinator.proc.pid)
    pool = wait_until(lambda: parsing_processes(coordinator), 30, "the coordinator's parsing processes")
    cluster.coordinator.proc.kill()
    gone, alive = psutil.wait_procs(pool, timeout=10)
    assert not alive, f"parsing processes outlived their coordinator: {[p.pid for p in alive]}"
    assert len(gone) == len(pool) >= 1
