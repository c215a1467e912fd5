"""Smoke run of the benchmark harness (make test): tiny images, tiny budgets,
no Mitsuba, no service. It runs the trade part (reference, PT and PM sweep,
equal-time analysis, CSV, markdown), the pmbias part, the throughput part (snell-bench) and
the viewer part end to end in a few seconds, and checks what they wrote."""
import csv
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parent
REPO = BENCH.parents[1]
BUILD = REPO / os.environ.get("BUILD", "build")
sys.path.insert(0, str(BENCH))

from harness import analysis, metrics  # noqa: E402

SNELL_BENCH = BUILD / "tests" / "bench" / "snell-bench"
PEAK_RSS = BUILD / "tests" / "bench" / "snell-peak-rss"  # the harness measures memory through it


def test_metrics_known_values():
    ref = {"rgb": np.full((4, 4, 3), 0.5), "variance": np.zeros((4, 4, 3))}
    assert metrics.relmse(ref["rgb"], ref["rgb"])[0] == 0
    x = ref["rgb"] + 0.1
    assert math.isclose(metrics.relmse(x, ref["rgb"])[0], 0.01 / (0.25 + metrics.EPS))
    assert math.isclose(metrics.rmse(x, ref["rgb"]), 0.1)
    assert math.isclose(metrics.smape(x, ref["rgb"]), 0.2 / (1.1 + metrics.EPS))
    # The reference's own noise is subtracted.
    noisy = {"rgb": ref["rgb"], "variance": np.full((4, 4, 3), 0.001)}
    corrected, raw = metrics.relmse(x, noisy["rgb"], noisy["variance"])
    assert math.isclose(raw - corrected, 0.001 / (0.25 + metrics.EPS))


def test_equal_time_interpolation_is_exact_on_power_laws():
    pts = [(t, 0.5 / t) for t in (1.0, 4.0, 16.0)]
    assert math.isclose(analysis.error_at(pts, 2.0), 0.25, rel_tol=1e-9)
    assert math.isclose(analysis.error_at(pts, 64.0), 0.5 / 64, rel_tol=1e-9)  # extrapolated
    assert math.isclose(analysis.time_to(pts, 0.05), 10.0, rel_tol=1e-9)
    levelled = [(1.0, 0.1), (4.0, 0.05), (16.0, 0.05)]
    assert analysis.time_to(levelled, 0.01) is None


@pytest.mark.needs_built(BUILD / "renderer" / "snell", SNELL_BENCH, PEAK_RSS)
def test_harness_end_to_end(tmp_path):
    parts = "trade,pmbias,throughput,viewer"
    out = tmp_path / "results"
    p = subprocess.run([sys.executable, "-m", "harness.bench", "--smoke", "--build", str(BUILD), "--out", str(out),
                        "--parts", parts], cwd=BENCH, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr

    rows = list(csv.DictReader(open(out / "sweep_cornell.csv")))
    assert {r["integrator"] for r in rows} == {"pt", "pm"}
    for r in rows:
        assert float(r["seconds"]) > 0 and float(r["relmse_raw"]) > 0 and float(r["rmse"]) > 0
    # The path tracer converges: 16x the samples gives well under half the error.
    pt = {int(r["units"]): float(r["relmse"]) for r in rows if r["integrator"] == "pt" and r["config"] == "default"}
    assert pt[16] < 0.5 * pt[1], pt
    # The reference is cached by scene hash: a second run reuses it.
    assert len(list((out / "cache" / "references").glob("cornell-*/pt.exr"))) == 1

    summary = (out / "summary.md").read_text()
    assert "## Targets" in summary and "## 1. Error against time" in summary and "cores" in summary
    assert "Snell benchmark: targets" in p.stdout
    tp = list(csv.DictReader(open(out / "throughput.csv")))
    assert {int(r["threads"]) for r in tp} == {1, 2}
    for r in tp:
        # The batched loop's rays go through Embree's packets, so it may beat the
        # single-ray ceiling (1.4-1.7x on cornell); it cannot beat the packet ceiling
        # measured on the same rays by much, so past 1.5x of that the count is wrong.
        assert float(r["fraction"]) > 0 and 0 < float(r["fraction_packet"]) < 1.5, r
        assert int(r["bvh_mismatches"]) == 0
        # The recorder reproduces the renderer's ray mix (same rays per camera path, within noise).
        assert abs(float(r["rays_per_path_recorded"]) / float(r["rays_per_path_renderer"]) - 1) < 0.15
    assert (out / "memory.csv").exists() and (out / "photon_rates.csv").exists()
    viewer = list(csv.DictReader(open(out / "viewer.csv")))
    assert viewer[0]["decoder"] == "workers" and int(viewer[0]["errors"]) == 0 and int(viewer[0]["tiles_applied"]) > 0
    assert "## 5. Viewer responsiveness" in summary
    # The pm bias at each preset and of the remedies, against pt; the final preset's target row.
    bias = list(csv.DictReader(open(out / "pm_bias.csv")))
    assert [r["preset"] for r in bias] == ["draft", "preview", "final", "final, boundary_correction=false"]
    for r in bias:
        assert 0 <= float(r["worst_region"]) < 1 and float(r["pm_region_noise"]) > 0
    assert "## 1b. Photon-mapping bias at each preset" in summary and "pm at the final preset" in summary


@pytest.mark.needs_built(BUILD / "renderer" / "snell", SNELL_BENCH)
def test_timed_render_is_the_cli_render(tmp_path):
    """The peer part times Snell with `snell-bench render` (around render_image, as it
    times Mitsuba around mi.render): that must be the render `snell render` makes,
    bit for bit, and its timing must leave the EXR write out (reported beside it)."""
    from harness.common import Env, read_exr, render_timed, scene_variant
    env = Env(build=BUILD, out=tmp_path, work=tmp_path)
    scene = scene_variant("cornell", tmp_path, 24, 16)
    params = {"max_depth": 8, "split": 1, "rr_depth": 5}
    timed = render_timed(env, scene, 3, tmp_path / "timed.exr", threads=2, seed=7, params=params, tile_size=8)
    cli = tmp_path / "cli.exr"
    subprocess.run([str(env.cli), "render", str(scene), "--spp", "3", "--threads", "2", "--seed", "7", "--tile-size",
                    "8", "-q", "-o", str(cli), "--param", "max_depth=8", "--param", "split=1", "--param", "rr_depth=5"],
                   check=True, timeout=120)
    a, b = read_exr(tmp_path / "timed.exr"), read_exr(cli)
    for channel in ("rgb", "variance", "samples"):
        assert np.array_equal(a[channel], b[channel]), channel
    assert timed["camera_paths"] == 24 * 16 * 3
    assert timed["cpu_seconds"] > 0 and timed["seconds"] > 0 and timed["write_cpu_seconds"] >= 0


@pytest.mark.needs_built(BUILD / "gen" / "python" / "queue_pb2.py")
def test_transport_floor_measures_moving_a_result(tmp_path):
    """The queue part's floor (harness/transport_floor.py): a real grpc.aio server and a
    real redis-server, each result's bytes received, written and read back. Its figures
    must be positive and grow with the result: a tile-64 result has 16x the bytes of a
    tile-16 one (272 KB against 17 KB), far beyond the noise of a shared machine."""
    from harness import transport_floor
    from harness.common import Env
    rows = {r["tile_size"]: r for r in transport_floor.floor(Env(build=BUILD, out=tmp_path, work=tmp_path, smoke=True),
                                                              (16, 64))}
    assert rows[16]["result_kb"] == 17 and rows[64]["result_kb"] == 272  # 68 bytes a pixel
    assert rows[16]["results_per_call"] == 16 and rows[64]["results_per_call"] == 3  # the reporter's 1 MiB bound
    for r in rows.values():
        assert r["receive_ms"] > 0 and r["write_ms"] > 0 and r["read_ms"] > 0
        assert r["floor_ms"] == r["receive_ms"] + r["write_ms"] + r["read_ms"]
    assert rows[64]["floor_ms"] > 2 * rows[16]["floor_ms"], rows
