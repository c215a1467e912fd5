"""Issue 6 §5: a render given a target error or a time budget instead of spp.

Target error. For each example scene (32x32, path tracer) the service renders
until its estimate rel_error = sqrt(mean over pixels of var_of_mean/(mean^2+eps))
falls below the target t (trusted from 16 spp on). The achieved relMSE is then
measured against a CLI reference of REF_SPP spp rendered once per session with
another seed; the reference's own noise adds its relMSE to the measurement
(independent errors), so that is subtracted, using the reference's variance
channels. The result must lie in [t^2 / 20, 2 t^2]. Where the factors come from:
  upper, 2: the stop rule guarantees estimate <= t, but the estimate is itself
    a sample statistic: at the low sample counts where these renders stop
    (31-255 spp), a pixel whose rare paths (caustics through glass or water)
    have not shown up yet reports too small a variance. Measured: glass 0.55 t^2
    at 31 spp (1.4 t^2 when it was allowed to stop at 15). The factor 2
    (sqrt 2 in rel_error) is the allowance.
  lower, 1/20: the estimate is conservative in ways that multiply: the last
    pass may overshoot the samples needed by up to 2x (passes double); the
    sampler is Owen-scrambled Sobol, whose error falls faster than the i.i.d.
    variance/n the estimate assumes (estimate^2 / measured relMSE: 7.9 on the
    Cornell box, 3 on underwater); and the channel average's variance is bounded
    by the average channel variance (equal for grey pixels). 2 x 8 = 16 < 20.
Photon mapping is biased (the gather radius), which the variance cannot see, so
the target test is the path tracer's; a pm render accepts the same budgets.
"""

import numpy as np
import pytest
from cluster import CLI_BIN, WORKER_BIN, Cluster, cli_render, mesh_files, scene_at

from snell_service.queue.estimate import EPS, rel_mse

pytestmark = pytest.mark.needs_built(WORKER_BIN, CLI_BIN)

SIZE = 32
REF_SPP = 1024
TARGET = 0.1
SCENE_NAMES = ("cornell", "underwater", "glass")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    with Cluster(tmp_path_factory.mktemp("logs"), workers=2) as c:
        yield c


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    """name -> (scene JSON, its mesh files, CLI reference EXR), made once."""
    out = tmp_path_factory.mktemp("budget")
    made = {}
    for name in SCENE_NAMES:
        scene, path = scene_at(name, out, SIZE, SIZE)
        made[name] = (scene, mesh_files(scene, out), cli_render(path, out / f"{name}.exr", "pt", REF_SPP, seed=1234))
    return made


def reference_rel_mse(ref: dict) -> float:
    """The reference's own expected relMSE, from its variance channels (same estimator)."""
    m = ref["rgb"].reshape(-1, 3).mean(axis=1).astype(np.float64)
    v = ref["variance"].reshape(-1, 3).mean(axis=1).astype(np.float64)
    return float(np.mean(v / (m * m + EPS)))


def render(cluster, scene: dict, files: dict, seed: int, **budget) -> tuple[dict, dict]:
    r = cluster.submit({"scene": scene, "renders": [{"name": "pt", "integrator": "pt", **budget}],
                        "tile_size": 16, "seed": seed}, files)
    assert r.status_code == 201, r.text
    job = cluster.wait_job(r.json()["id"], 300)
    assert job["status"] == "done", job["error"]
    return job["renders"][0], cluster.exr(job["id"], "pt")


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_target_error_is_reached_within_the_stated_factor(cluster, scenes, name, capsys):
    scene, files, ref = scenes[name]
    status, image = render(cluster, scene, files, seed=1, target_rel_error=TARGET)
    measured = rel_mse(image["rgb"], ref["rgb"]) - reference_rel_mse(ref)
    achieved = status["achieved"]
    assert achieved["rel_error"] <= TARGET and status["passes_total"] is None
    with capsys.disabled():
        print(f"\n  {name} {SIZE}x{SIZE}: target {TARGET}, estimate {achieved['rel_error']:.4f} at "
              f"{status['samples']} spp in {achieved['time_s']:.2f} s; measured relMSE {measured:.5f} = "
              f"{measured / TARGET ** 2:.2f} x target^2 (estimate^2 / measured {achieved['rel_error'] ** 2 / measured:.1f})")
    assert TARGET ** 2 / 20 <= measured <= 2 * TARGET ** 2


def test_time_budget_is_used_and_reported(cluster, scenes, capsys):
    """Passes are queued while they end within the budget at the rate measured over
    the finished passes, and the first that would not is cut to the samples that
    fit. The rate includes the first pass's start-up (scene fetch and build), so
    it is pessimistic early, and the last decision is made one pass ahead: at
    least 60% of the budget is used. It overruns only if throughput drops after
    that decision, by at most about the last pass: 1.5 x the budget, plus 0.5 s."""
    scene, files, _ = scenes["cornell"]
    budget = 4.0
    status, image = render(cluster, scene, files, seed=2, time_budget_s=budget)
    time_s = status["achieved"]["time_s"]
    with capsys.disabled():
        print(f"\n  cornell {SIZE}x{SIZE}: time budget {budget} s, used {time_s:.2f} s, {status['samples']} spp")
    assert 0.6 * budget <= time_s <= 1.5 * budget + 0.5
    assert set(image["samples"].ravel()) == {float(status["samples"])}
    assert status["budget"] == {"time_budget_s": budget} and status["achieved"]["rel_error"] is not None
