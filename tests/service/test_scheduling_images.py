"""Pass affinity, work stealing and batched leases change who renders what and in
which order results arrive; they must not change the image. Real redis-server,
coordinator and snell-worker processes against the `snell` CLI.

The coordinator merges a tile's passes in pass order whatever order they arrive
in (queue/commit.py), as the CLI adds a photon-mapping render's passes, so a pm
image is bit-identical to the CLI's. A pt pass is a sum over several samples in
the worker while the CLI adds a pixel's samples one by one: equal to 1 ulp
(image_compare.py says why)."""
import json

import pytest
from cluster import CLI_BIN, SCENES, WORKER_BIN, cli_render, scene_at
from image_compare import compare

pytestmark = pytest.mark.skipif(not (WORKER_BIN.exists() and CLI_BIN.exists()),
                                reason="snell-worker and snell are not built (make build)")

SIZE = 32
PM = {"photons_per_pass": 20000}


@pytest.fixture(scope="module")
def references(tmp_path_factory):
    out = tmp_path_factory.mktemp("references")
    _, path = scene_at("cornell", out, SIZE, SIZE)
    return {"pt": cli_render(path, out / "pt.exr", "pt", 24, seed=9),
            "pm": cli_render(path, out / "pm.exr", "pm", 6, seed=9, params=PM)}


@pytest.mark.parametrize("workers", [1, 3])
def test_images_equal_the_cli_whoever_renders_which_tiles(make_cluster, references, workers, capsys):
    cluster = make_cluster(workers=workers)
    scene = json.loads((SCENES / "cornell.json").read_text())
    scene["camera"].update(width=SIZE, height=SIZE)
    r = cluster.submit({"scene": scene, "seed": 9, "tile_size": 8, "renders": [
        {"name": "pt", "integrator": "pt", "spp": 24}, {"name": "pm", "integrator": "pm", "passes": 6, "params": PM}]})
    assert r.status_code == 201, r.text
    done = cluster.wait_job(r.json()["id"], 180)
    assert done["status"] == "done", done["error"]
    compare(cluster.exr(done["id"], "pt"), references["pt"])
    pm = compare(cluster.exr(done["id"], "pm"), references["pm"])
    assert pm["colour_bit_identical"] == 1.0 and pm["variance_bit_identical"] == 1.0, pm
    maps = next(x for x in done["renders"] if x["name"] == "pm")["photon_maps_per_pass"]
    assert 1.0 <= maps <= workers  # each pass's map built at least once, at most once per worker
    with capsys.disabled():
        print(f"\n  cornell {SIZE}x{SIZE}, {workers} worker(s): photon maps built per pass {maps:.2f}")
