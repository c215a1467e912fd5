"""End to end with real processes: redis-server, coordinators, C++ snell-worker
processes and the `snell` CLI as the reference, over gRPC and HTTP on 127.0.0.1.
Small images (64x64 and less) keep the suite to a few minutes on 2 cores."""
import json
import signal
import subprocess
import time

import httpx
import pytest
from cluster import CLI_BIN, SCENES, VENV_BIN, WORKER_BIN, child_env, cli_render, read_exr, scene_at, wait_until
from image_compare import compare

from snell_service.proto import scene_pb2
from snell_service.queue import keys

pytestmark = pytest.mark.needs_built(WORKER_BIN, CLI_BIN)

SIZE = 64
PM_PARAMS = {"photons_per_pass": 20000}
BAD = SCENES.parents[1] / "tests" / "data" / "bad_scenes"


@pytest.fixture(scope="session")
def references(tmp_path_factory):
    """CLI renders of example scenes, made once per session: (scene, size, integrator, units, seed) -> EXR."""
    out, made = tmp_path_factory.mktemp("references"), {}

    def reference(name: str, integrator: str, units: int, seed: int = 0, size: int = SIZE, params=None):
        key = (name, size, integrator, units, seed, json.dumps(params, sort_keys=True))
        if key not in made:
            _, path = scene_at(name, out, size, size)
            made[key] = cli_render(path, out / f"{len(made)}.exr", integrator, units, seed, params=params)
        return made[key]
    return reference


def job_body(name: str, renders: list[dict], seed: int = 0, tile_size: int = 16, size: int = SIZE) -> dict:
    scene = json.loads((SCENES / f"{name}.json").read_text())
    scene.setdefault("camera", {}).update(width=size, height=size)
    return {"scene": scene, "renders": renders, "tile_size": tile_size, "seed": seed}


def submit(cluster, body, files=None, url=None) -> dict:
    r = cluster.submit(body, files, url)
    assert r.status_code == 201, r.text
    return r.json()


def progress(cluster, job_id: str) -> int:
    return sum(r["passes_done"] * r["tiles_per_pass"] + r["tiles_done_current_pass"]
               for r in cluster.job(job_id)["renders"])


def test_cornell_with_two_workers_equals_the_cli(make_cluster, references, capsys):
    """What the README says of service images, exactly: equal sample counts; pm bit
    for bit; pt within 1 ulp (compare()) and almost always bit for bit. A pt value
    differs only where the two double sums (the worker's per-pass sums added by the
    coordinator, the CLI's sample by sample: ~n 2^-53 apart, relatively) straddle a
    float32 rounding boundary, a chance of about n 2^-29 per value: ~1e-7 at n = 40,
    so none of these 12288 is expected to differ, and 0.1% is allowed."""
    cluster = make_cluster(workers=2)
    job = submit(cluster, job_body("cornell", [{"name": "pt", "integrator": "pt", "spp": 40},
                                               {"name": "pm", "integrator": "pm", "passes": 4, "params": PM_PARAMS}],
                                   seed=7))
    done = cluster.wait_job(job["id"], 120)
    assert done["status"] == "done", done["error"]
    pt = compare(cluster.exr(job["id"], "pt"), references("cornell", "pt", 40, seed=7))
    pm = compare(cluster.exr(job["id"], "pm"), references("cornell", "pm", 4, seed=7, params=PM_PARAMS))
    assert pm["colour_bit_identical"] == pm["variance_bit_identical"] == 1.0, pm
    assert pt["colour_bit_identical"] >= 0.999, pt
    workers = httpx.get(f"{cluster.url}/api/v1/workers", headers=cluster.headers("admin")).json()["workers"]
    assert all(w["tiles_done"] > 0 for w in workers) and len(workers) == 2
    with capsys.disabled():
        print(f"\n  cornell {SIZE}x{SIZE}, 2 workers: pt 40 spp {pt}, pm 4 passes {pm}")


def test_cornell_at_811_spp_in_one_tile_equals_the_cli(make_cluster, references, capsys):
    """The case that once differed from the CLI by up to 940 ulp: one 64x64 tile at
    811 spp, which the coordinator cuts into passes of 1, 2, 4, ..., 32 spp, then 32
    at a time (the last [799, 811)), leased by two workers. A camera ray through an
    edge of the short block met two faces at one t, and Embree's choice between them
    followed its traversal, which each worker's batches pick by timing; the closest
    hit is now a function of the ray alone (renderer/src/embree/bvh.cpp). Bounds as
    above: within 1 ulp (compare()), and a value differs only where the double sums
    straddle a float32 boundary, about n 2^-29 = 1.5e-6 per value at n = 811, so
    none of the 12288 is expected to; 0.1% is allowed."""
    cluster = make_cluster(workers=2)
    job = submit(cluster, job_body("cornell", [{"name": "pt", "integrator": "pt", "spp": 811}], seed=0, tile_size=SIZE))
    done = cluster.wait_job(job["id"], 600)
    assert done["status"] == "done", done["error"]
    pt = compare(cluster.exr(job["id"], "pt"), references("cornell", "pt", 811, seed=0))
    assert pt["colour_bit_identical"] >= 0.999, pt
    with capsys.disabled():
        print(f"\n  cornell {SIZE}x{SIZE} in one tile, 811 spp: {pt}")


def test_a_worker_killed_mid_job_loses_no_tile_and_counts_none_twice(make_cluster, references):
    cluster = make_cluster(workers=2)
    job = submit(cluster, job_body("cornell", [{"name": "pt", "integrator": "pt", "spp": 96}], seed=1, tile_size=32))
    victim = cluster.workers[0]
    wait_until(lambda: progress(cluster, job["id"]) >= 8, 60, "some progress")
    held = freeze_holding_a_lease(cluster, victim)
    victim.kill()
    done = cluster.wait_job(job["id"], 120)
    assert done["status"] == "done", done["error"]
    compare(cluster.exr(job["id"], "pt"), references("cornell", "pt", 96, seed=1))  # every pixel exactly 96 spp
    assert cluster.metrics()["snell_tasks_reclaimed_total"] >= len(held) >= 1


def held_leases(r, worker_name: str) -> list[keys.TaskRef]:
    """The tasks a worker holds a lease on now (every lease is in keys.LEASES; its
    record names the holder of the current attempt)."""
    held = []
    for task_id in r.zrange(keys.LEASES, 0, -1):
        attempt = r.hget(keys.task(task_id.decode()), "attempt")
        holder = attempt and r.hget(keys.task(task_id.decode()), keys.holder_field(int(attempt)))
        if holder and holder.decode().endswith("|" + worker_name):
            held.append(keys.parse_task_id(task_id.decode()))
    return held


def freeze_holding_a_lease(cluster, worker, timeout: float = 60) -> list:
    """SIGSTOP the worker at a moment it holds a lease, so that killing it then
    certainly loses a tile in flight; returns the tasks it holds."""
    r = cluster.redis.client()

    def frozen_with_lease():
        worker.proc.popen.send_signal(signal.SIGSTOP)
        time.sleep(0.15)  # let an RPC already sent finish on the coordinator
        held = held_leases(r, worker.name)
        if not held:
            worker.proc.popen.send_signal(signal.SIGCONT)
            time.sleep(0.05)
        return held
    return wait_until(frozen_with_lease, timeout, f"{worker.name} to hold a lease", interval=0)


def test_a_coordinator_restarted_mid_job_finishes_it(make_cluster, references):
    cluster = make_cluster(workers=2)
    job = submit(cluster, job_body("cornell", [{"name": "pt", "integrator": "pt", "spp": 96}], seed=2))
    wait_until(lambda: progress(cluster, job["id"]) >= 4, 60, "some progress")
    cluster.coordinator.restart()
    done = cluster.wait_job(job["id"], 120)
    assert done["status"] == "done", done["error"]
    compare(cluster.exr(job["id"], "pt"), references("cornell", "pt", 96, seed=2))
    for w in cluster.workers:
        # They rode out the outage, saying so once each way, not once per retry (a
        # retry every backoff step over the outage would say it about ten times). A
        # stopping coordinator may still answer a call in flight after the first
        # refusal, so one more down-and-up pair is allowed; every down has its up.
        log = w.proc.log_text()
        downs, ups = log.count("unreachable"), log.count("reachable again")
        assert w.proc.alive() and 1 <= downs <= 2 and downs == ups, log


def test_two_coordinators_on_one_redis_serve_one_job(make_cluster, references):
    cluster = make_cluster(coordinators=2)
    a, b = cluster.coordinators
    cluster.add_worker(a)
    cluster.add_worker(b)
    job = submit(cluster, job_body("cornell", [{"name": "pt", "integrator": "pt", "spp": 24}], seed=3), url=a.url)
    done = cluster.wait_job(job["id"], 120, url=b.url)
    assert done["status"] == "done", done["error"]
    compare(cluster.exr(job["id"], "pt"), references("cornell", "pt", 24, seed=3))
    tiles = {w["worker_id"]: w["tiles_done"]
             for w in httpx.get(f"{b.url}/api/v1/workers", headers=cluster.headers("admin")).json()["workers"]}
    assert all(tiles[w.name] > 0 for w in cluster.workers), tiles


def test_snell_submit_wait_downloads_what_the_cli_renders(make_cluster, references, tmp_path):
    cluster = make_cluster(workers=2)
    _, scene = scene_at("glass", tmp_path, 48, 48)  # its mesh file goes up with the job
    out = tmp_path / "out"
    run = subprocess.run([str(VENV_BIN / "snell-submit"), str(scene), "--server", cluster.url, "--render",
                          "pt:pt:spp=16", "--seed", "5", "--tile-size", "16", "--wait", "-o", str(out)],
                         capture_output=True, text=True, timeout=180, env=child_env(SNELL_TOKEN=cluster.tokens["alice"]))
    assert run.returncode == 0, run.stdout + run.stderr
    compare(read_exr(next(out.glob("*pt.exr"))), references("glass", "pt", 16, seed=5, size=48))
    fetches = [w.proc.log_text().count("fetched blob") for w in cluster.workers]
    assert max(fetches) == 1, fetches  # the mesh travelled once to each worker that rendered


def test_snell_submit_prints_the_field_path_of_bad_input(make_cluster, tmp_path):
    cluster = make_cluster()
    (tmp_path / "token").write_text(cluster.tokens["bob"] + "\n")
    run = subprocess.run([str(VENV_BIN / "snell-submit"), str(BAD / "negative_ior.json"), "--server", cluster.url,
                          "--token-file", str(tmp_path / "token")], capture_output=True, text=True, timeout=60,
                         env=child_env())
    assert run.returncode != 0 and "scene.shapes[0].material.dielectric.ior:" in run.stderr


def test_cancel_stops_the_work(make_cluster):
    cluster = make_cluster(task_paths=1 << 20)  # one 64x64 tile, passes doubling up to 256 spp
    worker = cluster.add_worker()
    job = submit(cluster, job_body("cornell", [{"name": "pt", "integrator": "pt", "spp": 100000}], tile_size=64))
    wait_until(lambda: leased_pass(cluster, worker) >= 6, 60, "a long pass (64 spp) to start")
    assert httpx.delete(f"{cluster.url}/api/v1/jobs/{job['id']}", headers=cluster.headers()).json()["status"] \
        == "cancelled"
    # stopped mid-tile at its next heartbeat (300 ms), not at the end of the pass (~2 s)
    wait_until(lambda: "cancelled by the user" in worker.proc.log_text(), 1.5, "the worker to stop the tile")
    r = cluster.redis.client()
    leases = int(r.hget(keys.job(job["id"]), "leases"))
    other = submit(cluster, job_body("cornell", [{"name": "pt", "integrator": "pt", "spp": 4}], size=32))
    assert cluster.wait_job(other["id"], 60)["status"] == "done"  # the worker moved on
    assert int(r.hget(keys.job(job["id"]), "leases")) == leases  # no tile of the cancelled job leased since
    assert r.scard(keys.job_leases(job["id"])) == 0
    assert not [k for k in r.scan_iter(match=keys.pass_stream(job["id"], "*", "*")) if r.type(k) == b"stream"]
    m = cluster.metrics()
    assert m["snell_tasks_leased"] == 0 and m["snell_tasks_queued"] == 0 and m['snell_jobs{status="cancelled"}'] == 1


RENDERER_CASES = [c for c in json.loads((BAD / "cases.json").read_text())["cases"] if c["stage"] == "renderer"]


def test_scenes_the_renderer_rejects_are_refused_at_submit_and_by_a_worker(make_cluster):
    """The coordinator validates with the renderer's own checks (the cross-field ones
    too), so these never reach a worker; a worker still checks what it is handed
    (defence in depth), shown by a bad scene written into Redis past the coordinator."""
    cluster = make_cluster()
    render = [{"name": "pt", "integrator": "pt", "spp": 2}]
    for case in RENDERER_CASES:
        r = cluster.submit({"scene": json.loads((BAD / case["file"]).read_text()), "renders": render})
        assert r.status_code == 422 and r.json()["detail"]["field"] == "scene." + case["field"], r.text
        assert case.get("message_contains", "") in r.json()["detail"]["message"]
    r = cluster.submit({"scene": {"shapes": [{"mesh": {"file": "corrupt.obj"}}]}, "renders": render},
                       files={"corrupt.obj": (BAD / "corrupt.obj").read_bytes()})
    # The field the user wrote (file), not the content hash the service adds.
    assert r.status_code == 422 and r.json()["detail"]["field"] == "scene.shapes[0].mesh.file", r.text
    assert r.json()["detail"]["message"].startswith("cannot read mesh")

    bad = submit(cluster, {"scene": {"camera": {"width": 8, "height": 8}, "shapes": [
        {"mesh": {"positions": [0, 0, 0, 1, 0, 0, 0, 1, 0], "indices": [0, 1, 2]}}]}, "renders": render})
    rc = cluster.redis.client()
    scene_key = keys.scene(rc.hget(keys.job(bad["id"]), "scene_id").decode())
    stored = scene_pb2.Scene.FromString(rc.get(scene_key))
    stored.shapes[0].mesh.indices[2] = 7  # past the 3 vertices
    rc.set(scene_key, stored.SerializeToString(), keepttl=True)
    good = submit(cluster, job_body("cornell", [{"name": "pt", "integrator": "pt", "spp": 4}], size=32))
    cluster.add_worker()
    failed = cluster.wait_job(bad["id"], 60)
    assert failed["status"] == "failed" and failed["error"]["field"] == "scene.shapes[0].mesh.indices[2]", failed
    assert "does not exist" in failed["error"]["message"]
    assert cluster.wait_job(good["id"], 60)["status"] == "done"
    assert all(w.proc.alive() for w in cluster.workers)


def test_sigterm_hands_back_a_long_tile_and_exits_cleanly(make_cluster, references):
    # One 128x128 tile, passes doubling: of 200 spp the last pass (index 7) is 73 spp,
    # 1.2 M paths, well over the 0.1 s grace even for the batched path tracer on a fast
    # machine (37 spp came within 0.3 s on CI).
    cluster = make_cluster(task_paths=1 << 22)
    # One task per lease, so the worker holds the long pass alone (a batch would hand back both).
    worker = cluster.add_worker(extra=["--grace-s", "0.1", "--max-tasks", "1"])
    job = submit(cluster, job_body("cornell", [{"name": "pt", "integrator": "pt", "spp": 200}], seed=4,
                                   tile_size=128, size=128))
    wait_until(lambda: leased_pass(cluster, worker) >= 7, 120, "the long last pass (73 spp) to start")
    # The lease is in Redis before its reply reaches the worker: a SIGTERM in between
    # cancels the Lease call, and the coordinator hands it back (test_grpc_auth covers that).
    time.sleep(0.1)
    worker.proc.popen.send_signal(signal.SIGTERM)  # it has just begun: it cannot end within the grace
    assert worker.proc.popen.wait(10) == 0
    handed_back = worker.proc.log_text().count("handing back")  # every lease it held: the long tile
    assert handed_back >= 1
    assert cluster.metrics()["snell_tasks_released_total"] == handed_back
    cluster.add_worker()
    done = cluster.wait_job(job["id"], 120)
    assert done["status"] == "done", done["error"]
    assert cluster.metrics()["snell_tasks_reclaimed_total"] == 0  # handed back, not waited out
    compare(cluster.exr(job["id"], "pt"), references("cornell", "pt", 200, seed=4, size=128))


def test_sigterm_between_tiles_exits_at_once(make_cluster):
    cluster = make_cluster(workers=1)
    wait_until(lambda: "started" in cluster.workers[0].proc.log_text(), 30, "the worker to start")
    started = time.monotonic()
    assert cluster.workers[0].stop() == 0
    assert time.monotonic() - started < 3  # its blocking Lease was cancelled, not waited out


def leased_pass(cluster, worker) -> int:
    """The latest pass of the tasks the worker holds now (-1 if none)."""
    return max((t.pass_index for t in held_leases(cluster.redis.client(), worker.name)), default=-1)
