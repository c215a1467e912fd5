"""A bad job cannot stall others: a task that keeps getting lost fails its own job
after max_tries, naming the render, while a normal job beside it goes on. Real
redis-server, coordinator and snell-worker processes; the poison is played by
killing (SIGKILL) whichever worker holds a lease of the poison job, as a scene
that crashes or hangs its worker would."""
import json
import signal

import pytest
from cluster import CLI_BIN, SCENES, WORKER_BIN, wait_until
from test_end_to_end import held_leases

from snell_service.queue import keys

pytestmark = pytest.mark.skipif(not (WORKER_BIN.exists() and CLI_BIN.exists()),
                                reason="snell-worker and snell are not built (make build)")

MAX_TRIES = 3


def cornell(size: int, spp: int, tile: int) -> dict:
    scene = json.loads((SCENES / "cornell.json").read_text())
    scene["camera"].update(width=size, height=size)
    return {"scene": scene, "renders": [{"name": "pt", "integrator": "pt", "spp": spp}], "tile_size": tile}


def test_a_task_lost_max_tries_times_fails_its_job_and_the_job_beside_it_goes_on(make_cluster):
    cluster = make_cluster(lease_timeout_s=1.0, heartbeat_ms=200, max_tries=MAX_TRIES, task_paths=1 << 22)
    for _ in range(2):
        cluster.add_worker()
    r = cluster.redis.client()
    # The poison: photon-mapping passes of 2e6 photons (each a few seconds of tracing), so
    # a task of it is in flight long enough to be caught, again and again.
    poison = cluster.submit({**cornell(32, 8, 32), "renders": [
        {"name": "pm", "integrator": "pm", "passes": 8, "params": {"photons_per_pass": 2_000_000}}]}).json()
    normal = cluster.submit(cornell(32, 16, 16)).json()
    lost, task = [], None  # the normal job's tasks a killed worker held; the poison task followed
    for _ in range(MAX_TRIES):  # its lease is lost MAX_TRIES times: the next reclaim fails the job
        def holder():
            for w in cluster.workers:
                held = [t for t in held_leases(r, w.name) if t.job_id == poison["id"]]
                if w.proc.alive() and held and (task is None or task in held):
                    return w, held[0] if task is None else task
            return None
        victim, task = wait_until(holder, 60, "a worker to hold the poison task's lease")
        victim.proc.popen.send_signal(signal.SIGKILL)
        victim.proc.popen.wait(10)
        lost += [t.id for t in held_leases(r, victim.name) if t.job_id == normal["id"]]
        victim.kill()
        cluster.add_worker()
    failed = cluster.wait_job(poison["id"], 60)
    assert failed["status"] == "failed"
    assert failed["error"]["field"] == "renders[0]", failed
    assert f"tile 0 of render 'pm' pass {task.pass_index} was lost {MAX_TRIES} times" in failed["error"]["message"]
    done = cluster.wait_job(normal["id"], 120)
    assert done["status"] == "done", done["error"]
    # The normal job was delayed by at most one lease timeout per tile: its only
    # re-leases are of tiles a killed worker held (a batch holds one job's tiles, so
    # none waited behind the poison in a worker's queue), each lost once.
    tasks = sum(r_["tiles_per_pass"] * r_["passes_done"] for r_ in done["renders"])
    assert len(set(lost)) == len(lost)
    assert int(r.hget(keys.job(normal["id"]), "leases")) == tasks + len(lost)
