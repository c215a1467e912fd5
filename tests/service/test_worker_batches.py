"""Batched leases under a SIGKILL: a worker killed while it holds a batch of
tasks (one rendering, the rest waiting their turn) loses none of them, and the
image stays bit-identical to the CLI's (within image_compare.py's 1 ulp).
Images with 1, 2 and 3 batched workers are test_scheduling_images.py's and
test_end_to_end.py's."""
import signal

import pytest
from cluster import CLI_BIN, WORKER_BIN, cli_render, scene_at, wait_until
from image_compare import compare
from test_end_to_end import job_body
from test_worker_faults import freeze_holding_a_lease, leases_of, progress

pytestmark = pytest.mark.skipif(not (WORKER_BIN.exists() and CLI_BIN.exists()),
                                reason="snell-worker and snell are not built (make build)")


def test_a_worker_killed_holding_a_batch_loses_no_tile_and_counts_none_twice(make_cluster, tmp_path):
    cluster = make_cluster()
    victim = cluster.add_worker(extra=["--max-tasks", "8"])
    cluster.add_worker(extra=["--max-tasks", "8"])
    size = 64  # 16 tiles a pass
    r = cluster.submit(job_body("cornell", [{"name": "pt", "integrator": "pt", "spp": 48}], seed=22, tile_size=16,
                                size=size))
    assert r.status_code == 201, r.text
    job_id = r.json()["id"]
    wait_until(lambda: progress(cluster, job_id) >= 8, 60, "some progress")

    def holds_a_batch():
        held = freeze_holding_a_lease(cluster, victim)
        if len(held) < 2:
            victim.proc.popen.send_signal(signal.SIGCONT)
        return held if len(held) >= 2 else None
    held = wait_until(holds_a_batch, 60, "the victim to hold a batch", interval=0)
    victim.kill()
    job = cluster.wait_job(job_id, 120)
    assert job["status"] == "done", job["error"]
    _, path = scene_at("cornell", tmp_path, size, size)
    compare(cluster.exr(job_id, "pt"), cli_render(path, tmp_path / "ref.exr", "pt", 48, seed=22))
    assert cluster.metrics()["snell_tasks_reclaimed_total"] >= len(held)  # every task of the batch came back
    assert not leases_of(cluster, victim)
