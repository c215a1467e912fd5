"""Batched leases with real workers: images bit-identical to the CLI's (within
image_compare.py's 1 ulp) for pt and pm with 1, 2 and 3 workers, each leasing
up to 4 tasks at once and reporting the photon maps it holds, and under a
SIGKILL of a worker that holds a batch."""
import signal

import pytest
from cluster import CLI_BIN, WORKER_BIN, cli_render, scene_at, wait_until
from image_compare import compare
from test_end_to_end import job_body
from test_worker_faults import freeze_holding_a_lease, leases_of, progress

pytestmark = pytest.mark.skipif(not (WORKER_BIN.exists() and CLI_BIN.exists()),
                                reason="snell-worker and snell are not built (make build)")

SIZE = 32
PM = {"photons_per_pass": 20000}


@pytest.fixture(scope="module")
def references(tmp_path_factory):
    out = tmp_path_factory.mktemp("references")
    _, path = scene_at("cornell", out, SIZE, SIZE)
    return {"pt": cli_render(path, out / "pt.exr", "pt", 24, seed=21),
            "pm": cli_render(path, out / "pm.exr", "pm", 6, seed=21, params=PM)}


def body(renders, seed=21, tile_size=16, size=SIZE) -> dict:
    return job_body("cornell", renders, seed=seed, tile_size=tile_size, size=size)


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_batched_workers_render_what_the_cli_renders(make_cluster, references, workers, capsys):
    cluster = make_cluster(workers=workers)
    r = cluster.submit(body([{"name": "pt", "integrator": "pt", "spp": 24},
                             {"name": "pm", "integrator": "pm", "passes": 6, "params": PM}]))
    assert r.status_code == 201, r.text
    job = cluster.wait_job(r.json()["id"], 120)
    assert job["status"] == "done", job["error"]
    pt = compare(cluster.exr(job["id"], "pt"), references["pt"])
    pm = compare(cluster.exr(job["id"], "pm"), references["pm"])
    maps = next(x for x in job["renders"] if x["name"] == "pm")["photon_maps_built"]
    # Pass affinity: a pass's tiles go to the worker holding its map, so not
    # every worker builds every pass (6 passes of 4 tiles each).
    assert 6 <= maps < 6 * workers or workers == 1, maps
    with capsys.disabled():
        print(f"\n  {workers} worker(s): pt {pt['colour_bit_identical']:.3f} bit-identical, "
              f"pm {pm['colour_bit_identical']:.3f}; photon maps built {maps} for 6 passes")


def test_a_worker_killed_holding_a_batch_loses_no_tile_and_counts_none_twice(make_cluster, tmp_path):
    cluster = make_cluster()
    victim = cluster.add_worker(extra=["--max-tasks", "8"])
    cluster.add_worker(extra=["--max-tasks", "8"])
    size = 64  # 16 tiles a pass
    r = cluster.submit(body([{"name": "pt", "integrator": "pt", "spp": 48}], seed=22, size=size))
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
