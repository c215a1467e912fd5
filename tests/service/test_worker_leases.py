"""What tests/service/queue_client.py proves of the queue, proven again with the
real C++ snell-worker (real redis-server, coordinator and `snell` CLI): the late
report of a reclaimed lease is dropped and counted and the image still equals
the CLI's; a healthy worker's heartbeats keep its leases (no reclaim, no stale
result); a worker builds a scene once and a photon map once per pass; and a
worker refused by the coordinator backs off instead of hammering it.

Each test says how it was shown to fail on the bug it targets."""
import re
import signal
import socket
import threading
import time

import pytest
from cluster import CLI_BIN, SCENES, WORKER_BIN, cli_render, mesh_files, scene_at, wait_until
from image_compare import compare
from test_end_to_end import freeze_holding_a_lease, held_leases, job_body, progress, submit

pytestmark = pytest.mark.needs_built(WORKER_BIN, CLI_BIN)

SIZE = 32


def counter(cluster, name: str) -> float:
    return cluster.metrics()[f"snell_{name}_total"]


def test_a_late_report_of_a_reclaimed_lease_is_dropped_and_counted(make_cluster, tmp_path):
    """The victim is SIGSTOPped holding a lease, past the lease timeout, until the
    other worker has reclaimed it; then SIGCONT. It finishes that tile and reports
    it: the coordinator drops the report as stale and counts it, and the image
    equals the CLI's with every pixel at exactly its spp (a merged late report
    would add samples). Heartbeats are every 30 s here, beyond the freeze, so the
    worker learns nothing from a heartbeat first: the late report is certainly
    sent (with heartbeats as usual a resumed worker is usually told by its next
    beat and stops the tile itself; tests/netns/test_faults.py accepts either).
    Shown to fail: with lua.py's COMMIT refusing only 'denied' (accepting a
    stale attempt or a task already done) the late report was accepted and no
    drop came."""
    cluster = make_cluster(lease_timeout_s=1.0, heartbeat_ms=30000, task_paths=4096)  # 16 spp per 16x16 task
    victim = cluster.add_worker(extra=["--max-tasks", "1"])
    cluster.add_worker()
    job = submit(cluster, job_body("cornell", [{"name": "pt", "integrator": "pt", "spp": 256}], seed=5,
                                   tile_size=16, size=SIZE))
    # The scene is built and cached before the freeze, so the resumed victim needs no
    # GetScene (which its lost lease would be refused) before it reports.
    wait_until(lambda: "built scene" in victim.proc.log_text() and progress(cluster, job["id"]) >= 8, 60,
               "the victim to render")
    stale_before = counter(cluster, "results_stale_dropped")
    held = freeze_holding_a_lease(cluster, victim)
    assert len(held) == 1
    task_id = held[0].id
    wait_until(lambda: counter(cluster, "tasks_reclaimed") >= 1 and not held_leases(cluster.redis.client(),
                                                                                    victim.name), 30,
               "the frozen victim's lease to be reclaimed")
    victim.proc.popen.send_signal(signal.SIGCONT)
    line = rf"result of {re.escape(task_id)}\.\S+ dropped by the coordinator: (stale attempt 1|done)"
    wait_until(lambda: re.search(line, victim.proc.log_text()), 60, "the victim's late report to be dropped")
    assert counter(cluster, "results_stale_dropped") >= stale_before + 1
    done = cluster.wait_job(job["id"], 120)
    assert done["status"] == "done", done["error"]
    _, path = scene_at("cornell", tmp_path, SIZE, SIZE)
    compare(cluster.exr(job["id"], "pt"), cli_render(path, tmp_path / "ref.exr", "pt", 256, seed=5))
    assert victim.proc.alive()


HEARTBEAT_MS = 100


def test_healthy_workers_heartbeats_keep_every_lease(make_cluster, tmp_path):
    """Each task here renders 512 spp of a 32x32 tile (about 0.8 s of one core,
    longer on a loaded machine) against a 0.5 s lease timeout: only heartbeats
    keep those leases. A normal run must then reclaim nothing and drop no result,
    and every lease handed out is one committed tile.
    Shown to fail: the same run with heartbeat_ms 2000 (beats rarer than the
    timeout) reclaimed leases and dropped their late results."""
    cluster = make_cluster(workers=2, lease_timeout_s=0.5, heartbeat_ms=HEARTBEAT_MS, task_paths=1 << 19)
    job = submit(cluster, job_body("cornell", [{"name": "pt", "integrator": "pt", "spp": 1023}], seed=6,
                                   tile_size=32, size=SIZE))  # one tile, passes of 1, 2, ..., 512 spp
    done = cluster.wait_job(job["id"], 300)
    assert done["status"] == "done", done["error"]
    m = cluster.metrics()
    assert (m["snell_tasks_reclaimed_total"], m["snell_results_stale_dropped_total"],
            m["snell_tasks_handed_back_total"]) == (0, 0, 0)
    assert m["snell_tasks_leased_total"] == m["snell_tasks_done_total"] == 10
    for w in cluster.workers:
        assert not re.search(r"dropped|refused|stopped \S+: lease lost", w.proc.log_text()), w.proc.log_text()
    _, path = scene_at("cornell", tmp_path, SIZE, SIZE)
    compare(cluster.exr(job["id"], "pt"), cli_render(path, tmp_path / "ref.exr", "pt", 1023, seed=6))


def test_a_worker_builds_a_scene_once_and_a_photon_map_once_per_pass(make_cluster):
    """One worker renders two jobs of the glass scene (a mesh blob), pt and pm, in
    4 tiles of several passes each: it fetches the blob once, builds the scene once
    (its log says each), and builds each pm pass's photon map once for all the
    tiles of that pass (the render's photon_maps_per_pass, from the workers' stats).
    Shown to fail: with caches.cpp looking the scene up by lease id instead of
    scene id (a miss on every task), each pass's photon map was built once per
    tile (photon_maps_per_pass 4.0) and the scene once per task."""
    cluster = make_cluster(workers=1)
    worker = cluster.workers[0]
    renders = [{"name": "pt", "integrator": "pt", "spp": 7},
               {"name": "pm", "integrator": "pm", "passes": 3, "params": {"photons_per_pass": 5000}}]
    body = job_body("glass", renders, tile_size=16, size=SIZE)
    files = mesh_files(body["scene"], SCENES)
    jobs = [submit(cluster, body, files=files), submit(cluster, {**body, "seed": 1}, files=files)]
    for job in jobs:
        done = cluster.wait_job(job["id"], 300)
        assert done["status"] == "done", done["error"]
        pm = next(r for r in done["renders"] if r["name"] == "pm")
        assert pm["passes_done"] == 3 and pm["photon_maps_per_pass"] == 1.0, pm
    log = worker.proc.log_text()
    assert log.count("built scene ") == 1, log
    assert log.count("fetched blob ") == len(files) == 1, log


class CallCounter:
    """A TCP relay between a worker and its coordinator that counts the gRPC calls
    going through: each call opens an HTTP/2 stream with a HEADERS frame from the
    client (frame type 1; the 24-byte preface first). It only forwards bytes."""

    PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n"

    def __init__(self, target: tuple[str, int]):
        self.target, self.calls, self.connects = target, [], []
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.closed = False
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        while not self.closed:
            try:
                client, _ = self.server.accept()
            except OSError:
                return
            self.connects.append(time.monotonic())
            try:
                upstream = socket.create_connection(self.target)
            except OSError:  # the coordinator is down: the worker sees the connection drop
                client.close()
                continue
            threading.Thread(target=self._pipe, args=(upstream, client, False), daemon=True).start()
            threading.Thread(target=self._pipe, args=(client, upstream, True), daemon=True).start()

    def _pipe(self, src, dst, count: bool):
        buf = b""
        try:
            while data := src.recv(65536):
                dst.sendall(data)
                if count:
                    buf = self._frames(buf + data)
        except OSError:
            pass
        finally:
            for s in (src, dst):
                try:
                    s.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass

    def _frames(self, buf: bytes) -> bytes:
        if buf.startswith(self.PREFACE):
            buf = buf[len(self.PREFACE):]
        while len(buf) >= 9:
            length = int.from_bytes(buf[:3], "big")
            if len(buf) < 9 + length:
                break
            if buf[3] == 1:  # HEADERS: a new call
                self.calls.append(time.monotonic())
            buf = buf[9 + length:]
        return buf

    def close(self):
        self.closed = True
        self.server.close()


def test_a_refused_or_disconnected_worker_backs_off(make_cluster, tmp_path):
    """A worker whose token the coordinator refuses (UNAUTHENTICATED) retries, and
    its retries are spaced out: its gRPC calls through a counting relay over
    6 s are far fewer than an unpaced retry loop's. The worker's
    backoff starts at 100 ms and doubles to 2 s (client.cpp), so in 6 s its Lease
    loop makes about 7 calls (100+200+400+800+1600+2000 ms); allowing for other
    threads' calls, at most 15. At a fixed 100 ms it would make 60; the gaps
    between calls must also grow. The worker then gets a valid token and works.
    Then the coordinator stops: the worker's reconnect attempts (connections the
    relay accepts and drops) are paced by its channel's reconnect backoff, 100 ms
    growing to 1 s (client.cpp), so at most 12 in 4 s; once the coordinator is
    back the worker renders again.
    Shown to fail: with the backoff's doubling removed (client.cpp, a fixed 100 ms)
    the relay counted 52 calls in the 6 s; with the channel's reconnect backoff
    at 10 ms (client.cpp's GRPC_ARG_*_RECONNECT_BACKOFF_MS), 36 connections in the
    4 s (7 as built)."""
    cluster = make_cluster()
    relay = CallCounter(("127.0.0.1", cluster.coordinator.grpc_port))
    token = tmp_path / "bad.token"
    token.write_text("not-a-token\n")
    try:
        worker = cluster.add_worker(coordinator=f"127.0.0.1:{relay.port}", token_file=token)
        wait_until(lambda: "refused the worker's credentials" in worker.proc.log_text(), 30, "a refusal")
        start = len(relay.calls)
        window_s = 6.0
        time.sleep(window_s)
        calls = relay.calls[start:]
        assert 2 <= len(calls) <= 15, f"{len(calls)} calls in {window_s} s"
        gaps = [b - a for a, b in zip(calls, calls[1:])]
        assert max(gaps) >= 1.0, gaps  # the backoff has grown past the first steps
        token.write_text(cluster.tokens["worker"] + "\n")  # the operator fixes the token: re-read on a retry
        job = submit(cluster, job_body("cornell", [{"name": "pt", "integrator": "pt", "spp": 2}], size=16))
        assert cluster.wait_job(job["id"], 60)["status"] == "done"

        cluster.coordinator.stop()
        wait_until(lambda: "unreachable" in worker.proc.log_text(), 30, "the worker to lose the coordinator")
        start = len(relay.connects)
        time.sleep(4.0)
        reconnects = len(relay.connects) - start
        assert 1 <= reconnects <= 12, f"{reconnects} connection attempts in 4 s"
        cluster.coordinator.start()
        job = submit(cluster, job_body("cornell", [{"name": "pt", "integrator": "pt", "spp": 2}], size=16))
        assert cluster.wait_job(job["id"], 60)["status"] == "done"
        assert "reachable again" in worker.proc.log_text() and worker.proc.alive()
    finally:
        relay.close()
