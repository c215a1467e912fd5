"""Issue 13: renders given a target error or a time budget meet their terms.

Target error. For each example scene (32x32, path tracer) the service renders
until its estimate rel_error = sqrt(relMSE estimate) is at most the target t,
where the estimate is the spread of independent replicas (queue/estimate.py,
renderer/include/snell/tile_buffer.h), trusted from 16 spp on. The achieved
relMSE is measured against a CLI reference (conftest.py pt_reference) rendered once per
session with another seed; the reference's own noise adds its relMSE to the
measurement (independent errors), so it is subtracted, using the reference's
own estimate (its EXR's snell:rel_error). The issue's terms: the measured
relMSE lies in [0.5, 2] x t^2. Where the room in that goes:
  - the estimate's own noise: a mean over 1024 pixels' terms (its 95% interval,
    printed, is a few percent wide at these counts, wider on the caustic scenes);
  - the last pass: the plan cuts it to the samples the target needs at error ~
    1/sqrt(n) (schedule._target_total), which is pessimistic under QMC, so the
    render ends at or a little under t;
  - the measured relMSE's noise, like the estimate's.
Photon mapping's estimate is the variance only (its bias is not in it), so the
target test is the path tracer's; a pm render accepts the same budgets and says
"variance only" in error_kind.

Time budget. The clock is the test's: from the submission to the moment the job
is seen done (its `end` event arrives), and must be within +-5% of the budget,
on every example scene. The service's clock starts when the submission arrives
(the job's created_at), as the CLI's starts with its process. The plan queues
passes at the recent passes' rate, ahead of the pass in flight only when they
end in time with 10% to spare, and decides the last pass when nothing is in
flight: cut to what fits at the rate just measured (schedule._plan_time).
Passes are capped at 1/16 of the budget (schedule.PASS_SHARE), so the last pass
is short. What is left in the +-5%: the passes' rates move by ~10% and at times
20-30% from one pass to the next on a shared machine (printed), which moves the
end by that times the last pass's length (a 25% swing: ~2% of the budget); and
the time before the submission reaches the service (printed: 0.03-0.3 s at load
averages of 8-16 on 2 cores).
"""
import re
import time

import httpx
import numpy as np
import pytest
from cluster import CLI_BIN, REPO, SCENES, WORKER_BIN, Cluster, mesh_files, scene_at, wait_until

from snell_service.queue import keys
from snell_service.queue.estimate import REPLICAS, rel_mse

pytestmark = pytest.mark.needs_built(WORKER_BIN, CLI_BIN)

SIZE = 32
TARGET = 0.05  # every example scene needs well over the 16 spp the estimate is trusted from
SCENE_NAMES = ("cornell", "glass", "underwater", "underwater_reverse")
EVERY_SCENE = tuple(sorted(p.stem for p in SCENES.glob("*.json")))  # the time budget's
BUDGET_S = 6.0


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    with Cluster(tmp_path_factory.mktemp("logs"), workers=2) as c:
        yield c


@pytest.fixture(scope="module")
def scenes(tmp_path_factory, pt_reference):
    """name -> (scene JSON, its mesh files, CLI reference EXR), made once (the reference
    shared with the CLI's budget tests, conftest.py)."""
    out = tmp_path_factory.mktemp("budget")
    made = {}
    for name in SCENE_NAMES:
        scene, path = scene_at(name, out, SIZE, SIZE)
        made[name] = (scene, mesh_files(scene, out), pt_reference(name, SIZE))
    return made


def test_replica_count_is_the_renderers():
    """The coordinator reads REPLICAS from the renderer's module; it is the header's kReplicas."""
    header = (REPO / "renderer/include/snell/tile_buffer.h").read_text()
    assert int(re.search(r"kReplicas = (\d+);", header)[1]) == REPLICAS


def submit(cluster, scene: dict, files: dict, seed: int, **budget) -> str:
    r = cluster.submit({"scene": scene, "renders": [{"name": "pt", "integrator": "pt", **budget}],
                        "tile_size": 16, "seed": seed}, files)
    assert r.status_code == 201, r.text
    return r.json()["id"]


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_target_error_is_reached_within_the_stated_factor(cluster, scenes, name, capsys):
    scene, files, ref = scenes[name]
    job = cluster.wait_job(submit(cluster, scene, files, seed=1, target_rel_error=TARGET), 300)
    assert job["status"] == "done", job["error"]
    status, image = job["renders"][0], cluster.exr(job["id"], "pt")
    measured = rel_mse(image["rgb"], ref["rgb"]) - ref["meta"]["snell:rel_error"] ** 2
    achieved = status["achieved"]
    low, high = achieved["rel_error_interval"]
    with capsys.disabled():
        print(f"\n  {name} {SIZE}x{SIZE}: target {TARGET}, estimate {achieved['rel_error']:.4f} "
              f"[{low:.4f}, {high:.4f}] at {status['samples']} spp; measured relMSE {measured:.5f} = "
              f"{measured / TARGET ** 2:.2f} x target^2 (estimate^2 / measured {achieved['rel_error'] ** 2 / measured:.2f})")
    assert status["passes_total"] is not None or achieved["rel_error"] <= TARGET
    assert low <= achieved["rel_error"] <= high and status["error_kind"] == "variance"
    # the EXR carries the same estimate
    assert image["meta"]["snell:rel_error"] == pytest.approx(achieved["rel_error"], rel=1e-6)
    assert image["meta"]["snell:error_kind"] == "variance"
    assert 0.5 * TARGET ** 2 <= measured <= 2 * TARGET ** 2


def seen_ending(cluster, job_id: str) -> float:
    """time.monotonic() when the job's `end` event arrives (server-sent events: pushed as
    the job ends, where a poll of GET /jobs/{id} lagged by 0.1-0.2 s on a loaded machine)."""
    with httpx.stream("GET", f"{cluster.url}/api/v1/jobs/{job_id}/events", headers=cluster.headers(),
                      timeout=4 * BUDGET_S, verify=cluster.coordinator.verify) as r:
        for line in r.iter_lines():
            if line == "event: end":
                return time.monotonic()
    raise AssertionError(f"the events of job {job_id} stopped before its end")


@pytest.mark.parametrize("name", EVERY_SCENE)
def test_time_budget_is_met_by_the_clock(cluster, tmp_path, name, capsys):
    """64x64, so that the budget ends before the open-ended cap of samples (max_spp)."""
    scene, _ = scene_at(name, tmp_path, 64, 64)
    files = mesh_files(scene, tmp_path)
    start, start_epoch = time.monotonic(), time.time()
    job_id = submit(cluster, scene, files, seed=2, time_budget_s=BUDGET_S)
    wall = seen_ending(cluster, job_id) - start
    job = cluster.job(job_id)
    assert job["status"] == "done", job["error"]
    status = job["renders"][0]
    points = httpx.get(f"{cluster.url}/api/v1/jobs/{job_id}/renders/pt/history", headers=cluster.headers(),
                       verify=cluster.coordinator.verify).json()["points"]
    rates = [(b["samples"] - a["samples"]) / (b["elapsed_s"] - a["elapsed_s"]) for a, b in zip(points, points[1:])]
    with capsys.disabled():
        print(f"\n  {name} 64x64: time budget {BUDGET_S} s, {wall:.3f} s by the test's clock = {wall / BUDGET_S:.3f} x "
              f"(accepted {job['created_at'] - start_epoch:.3f} s after the test sent it; "
              f"{status['achieved']['time_s']:.3f} s from the first lease), {status['samples']} spp; "
              f"passes' rates (spp/s): {' '.join(f'{x:.0f}' for x in rates)}")
    assert 0.95 * BUDGET_S <= wall <= 1.05 * BUDGET_S
    image = cluster.exr(job_id, "pt")
    assert set(image["samples"].ravel()) == {float(status["samples"])}
    assert status["budget"] == {"time_budget_s": BUDGET_S} and status["achieved"]["rel_error"] is not None


def test_a_time_budgets_decisions_survive_a_redis_restart(make_cluster, tmp_path):
    """Redis is SIGKILLed during a time-budget render, once its passes' cap in time (the
    tail) is decided, and comes back from its AOF (appendfsync everysec; the decision is
    older than that). The tail is kept as it was decided, not decided again from the
    rates after the outage: passes queued before it keep their bounds and every pixel
    ends with the samples the render reports."""
    cluster = make_cluster(workers=2, redis={"appendonly": True})
    scene, _ = scene_at("cornell", tmp_path, 64, 64)
    job_id = submit(cluster, scene, {}, seed=4, time_budget_s=BUDGET_S)
    r = cluster.redis.client()
    key = keys.render(job_id, "pt")

    def tail():
        got = r.hmget(key, "tail_from", "tail_cap")
        return tuple(int(x) for x in got) if all(got) else None
    wait_until(tail, 30, "the time budget's tail to be decided")
    decided = tail()
    time.sleep(1.5)  # older than the AOF's fsync window
    cluster.redis.stop(kill=True)
    time.sleep(1.0)
    cluster.redis.start()
    job = cluster.wait_job(job_id, 120)
    assert job["status"] == "done", job["error"]
    assert tail() == decided
    status = job["renders"][0]
    assert set(cluster.exr(job_id, "pt")["samples"].ravel()) == {float(status["samples"])}


def test_pm_says_variance_only(cluster, scenes):
    scene, files, _ = scenes["cornell"]
    r = cluster.submit({"scene": scene, "renders": [{"name": "pm", "integrator": "pm", "passes": 16,
                                                     "params": {"photons_per_pass": 5000}}],
                        "tile_size": 16, "seed": 3}, files)
    assert r.status_code == 201, r.text
    job = cluster.wait_job(r.json()["id"], 300)
    assert job["status"] == "done", job["error"]
    status = job["renders"][0]
    assert status["error_kind"] == "variance only" and status["rel_error"] is not None
    assert cluster.exr(job["id"], "pm")["meta"]["snell:error_kind"] == "variance only"
