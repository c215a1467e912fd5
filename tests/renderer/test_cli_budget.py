"""Issue 13: `snell render --target-error` and `--time-budget` meet their terms.

Target error: on every example scene (32x32, path tracer) the CLI renders until
its estimate sqrt(relMSE) from independent replicas is at most the target t;
the relMSE measured against a converged reference (conftest.py pt_reference, another seed,
its own estimated relMSE subtracted: independent errors add) must lie in
[0.5, 2] x t^2, the issue's terms. The room in that factor covers the noise of
the estimate and of the measurement (means over 1024 pixels' terms: the
estimate's 95% interval, printed, is a few percent wide) and the last round,
which the CLI aims at the samples the target needs at the convergence rate it
measured between rounds (render_image.cpp next_round), so it ends at or a
little under t rather than up to 2x past it.

Time budget: the clock is the test's, around the whole process (start-up and
scene load included, as the budget is the command's wall time), within +-5%.
"""
import subprocess
import time

import pytest
from cluster import CLI_BIN, REPO, read_exr, scene_at

from snell_service.queue.estimate import rel_mse

pytestmark = pytest.mark.needs_built(CLI_BIN)

SIZE = 32
TARGET = 0.05
SCENES = ("cornell", "glass", "underwater", "underwater_reverse")


@pytest.fixture(scope="module")
def scenes(tmp_path_factory, pt_reference):
    out = tmp_path_factory.mktemp("cli_budget")
    made = {}
    for name in SCENES:
        _, path = scene_at(name, out, SIZE, SIZE)
        made[name] = (path, pt_reference(name, SIZE))
    return made


def snell(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([str(CLI_BIN), "render", *args], capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("name", SCENES)
def test_target_error_is_met(scenes, name, tmp_path, capsys):
    path, ref = scenes[name]
    out = tmp_path / "out.exr"
    p = snell(str(path), "--target-error", str(TARGET), "--threads", "2", "--seed", "5", "-o", str(out))
    assert p.returncode == 0, p.stderr
    image = read_exr(out)
    meta = image["meta"]
    measured = rel_mse(image["rgb"], ref["rgb"]) - ref["meta"]["snell:rel_error"] ** 2
    with capsys.disabled():
        print(f"\n  {name}: target {TARGET}, estimate {meta['snell:rel_error']:.4f} "
              f"[{meta['snell:rel_error_low']:.4f}, {meta['snell:rel_error_high']:.4f}] at "
              f"{int(image['samples'].max())} spp; measured relMSE = {measured / TARGET ** 2:.2f} x target^2")
    assert meta["snell:rel_error"] <= TARGET and meta["snell:error_kind"] == "variance (unbiased estimator)"
    assert meta["snell:rel_error_low"] <= meta["snell:rel_error"] <= meta["snell:rel_error_high"]
    assert 0.5 * TARGET ** 2 <= measured <= 2 * TARGET ** 2


# pm's unit is a pass with its photon map: fewer photons make it short beside the
# budget, since the end is within half a unit of it.
@pytest.mark.parametrize("integrator, budget, params", [("pt", 3.0, []), ("pm", 4.0, ["photons_per_pass=10000"])])
def test_time_budget_is_met_by_the_clock(scenes, integrator, budget, params, tmp_path, capsys):
    path, _ = scenes["cornell"]
    out = tmp_path / "out.exr"
    start = time.monotonic()
    p = snell(str(path), "--integrator", integrator, "--time-budget", str(budget), "--threads", "2", "-o", str(out),
              *[a for v in params for a in ("--param", v)])
    wall = time.monotonic() - start
    assert p.returncode == 0, p.stderr
    image = read_exr(out)
    with capsys.disabled():
        print(f"\n  cornell {integrator}: budget {budget} s, {wall:.3f} s by the test's clock, "
              f"{int(image['samples'].max())} units")
    assert 0.95 * budget <= wall <= 1.05 * budget
    assert len(set(image["samples"].ravel())) == 1  # every pixel has the same count
    if integrator == "pm":
        assert image["meta"]["snell:error_kind"] == "variance only"


def test_budget_flags_are_checked():
    p = snell(str(REPO / "renderer/scenes/cornell.json"), "--target-error", "0")
    assert p.returncode == 2 and "--target-error" in p.stderr
