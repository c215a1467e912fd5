"""Issue 13: the error estimate per pixel, the EXR's `error` channel.

`error` is the estimated standard error of a pixel's mean of the channel
average (R + G + B) / 3, from the spread of its independent replicas
(renderer ImageStats::error, coordinator queue/estimate.pixels, both
sqrt(replica_variance), the function the image's relMSE estimate sums).

Same in the CLI's and the service's EXRs: the two sum the replicas in a
different order (the CLI sample by sample, the service pass by pass), so
their doubles differ by rounding, ~n 2^-53 relative to the replica means m_r;
error is |m_0 - m_1| / 2 (two replicas of equal size), a difference, so that
rounding is amplified by m / error: checked to 1 float32 ulp or an absolute
1e-12 * (m + error), as image_compare checks variance; almost every pixel is
bit-identical (printed).

Right per pixel: over SEEDS renders of each scene at SPP against a converged
reference (REF_SPP, another seed), each pixel's estimated squared error
error^2 and its measured squared error (m - m_ref)^2 less the reference's own
error_ref^2 (independent errors add; unbiased, so a reference of 16x the
samples only adds noise), both relative, divided by m_ref^2 + eps as the
image's relMSE is, summed over pixels and seeds, have a ratio in [0.5, 2], the
issue's interval for the image's estimate; here within each quarter of the
pixels sorted by how noisy the reference's sample variance says they are (on
the Cornell box the noisiest quarter's measured error is ~30x the quietest's):
a constant estimate, the image's mean for every pixel, misses by those factors
(its ratios are printed beside: 7.6 to 0.25 on the Cornell box). The quarters are chosen from the
reference, independent of the renders tested, so the estimate's own noise does
not sort pixels into them. The ratio's noise: with 2 replicas a pixel's
estimate has 1 degree of freedom (chi-square(1)-like), so a sum of N unequal
terms has a relative standard deviation sqrt(2 / N_eff), N_eff = (sum w)^2 /
sum w^2; the ratio of two such sums ~ sqrt(4 / N_eff), printed: 0.08-0.17 for
most quarters, ~0.37 for the Cornell box's noisiest, whose error sits in a few
pixels at the light's edge (measured there: 0.77).
"""
import numpy as np
import pytest
from cluster import CLI_BIN, WORKER_BIN, cli_render, scene_at
from image_compare import compare, ulps

from snell_service.queue.estimate import EPS

pytestmark = pytest.mark.needs_built(WORKER_BIN, CLI_BIN)

SIZE = 32
SPP = 64
REF_SPP = 1024
SEEDS = range(11, 19)
SCENE_NAMES = ("cornell", "glass", "underwater", "caustic_corner")
QUARTERS = 4


def channel_average(image: dict) -> np.ndarray:
    return image["rgb"].astype(np.float64).mean(axis=-1)


def check_error_channels_agree(service: dict, cli: dict) -> float:
    """Assert the bound above; return the fraction of bit-identical pixels."""
    a, b = service["error"].astype(np.float64), cli["error"].astype(np.float64)
    allowed = 1e-12 * (np.abs(channel_average(cli)) + b)
    ok = (ulps(service["error"], cli["error"]) <= 1) | (np.abs(a - b) <= allowed)
    assert ok.all(), f"{np.count_nonzero(~ok)} error values out of bounds"
    return float(np.mean(service["error"] == cli["error"]))


def image_rel_mse_of_channel(image: dict) -> float:
    """The image's relMSE estimate from the error channel: mean of error^2 / (m^2 + eps)."""
    m = channel_average(image)
    return float(np.mean(image["error"].astype(np.float64) ** 2 / (m * m + EPS)))


def test_the_error_channel_is_the_same_in_cli_and_service_exrs(make_cluster, tmp_path, capsys):
    scene, path = scene_at("cornell", tmp_path, SIZE, SIZE)
    cluster = make_cluster(workers=2)
    params = {"photons_per_pass": 5000}
    r = cluster.submit({"scene": scene, "renders": [{"name": "pt", "integrator": "pt", "spp": 40},
                                                    {"name": "pm", "integrator": "pm", "passes": 4, "params": params}],
                        "tile_size": 16, "seed": 7})
    assert r.status_code == 201, r.text
    job = cluster.wait_job(r.json()["id"], 120)
    assert job["status"] == "done", job["error"]
    figures = {}
    for name, units, p in (("pt", 40, None), ("pm", 4, params)):
        service = cluster.exr(job["id"], name)
        cli = cli_render(path, tmp_path / f"{name}.exr", name, units, seed=7, params=p)
        assert "error" in service["channels"] and "error" in cli["channels"]
        compare(service, cli)
        figures[name] = check_error_channels_agree(service, cli)
        assert (cli["error"] > 0).mean() > 0.9  # the channel holds an estimate, not zeros
        # the channel is the estimate the header reports for the image, pixel by pixel
        for image in (service, cli):
            assert np.sqrt(image_rel_mse_of_channel(image)) == pytest.approx(image["meta"]["snell:rel_error"], rel=1e-4)
    with capsys.disabled():
        print(f"\n  cornell {SIZE}x{SIZE}: error channel bit-identical CLI vs service: pt {figures['pt']:.4f}, "
              f"pm {figures['pm']:.4f} of pixels")
    assert figures["pt"] >= 0.99 and figures["pm"] == 1.0


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_the_per_pixel_estimate_follows_the_measured_error(name, tmp_path, capsys):
    _, path = scene_at(name, tmp_path, SIZE, SIZE)
    ref = cli_render(path, tmp_path / "ref.exr", "pt", REF_SPP, seed=4242)
    m_ref = channel_average(ref).ravel()
    weight = 1 / (m_ref * m_ref + EPS)
    err_ref2 = ref["error"].astype(np.float64).ravel() ** 2
    estimated, measured = [], []
    for seed in SEEDS:
        image = cli_render(path, tmp_path / f"{seed}.exr", "pt", SPP, seed=seed)
        estimated.append(image["error"].astype(np.float64).ravel() ** 2 * weight)
        measured.append(((channel_average(image).ravel() - m_ref) ** 2 - err_ref2) * weight)
    estimated, measured = np.array(estimated), np.array(measured)
    constant = estimated.mean()  # what an estimate without per-pixel information would say
    noisiness = ref["variance"].astype(np.float64).mean(axis=-1).ravel() * weight
    figures = []
    for pixels in np.array_split(np.argsort(noisiness, kind="stable"), QUARTERS):
        est, meas = estimated[:, pixels], measured[:, pixels]
        n_eff = est.sum() ** 2 / (est ** 2).sum()
        figures.append((est.sum() / meas.sum(), np.sqrt(4 / n_eff), constant / meas.mean()))
    with capsys.disabled():
        print(f"\n  {name} {SIZE}x{SIZE}, {SPP} spp x {len(SEEDS)} seeds, quarters from quietest to noisiest: "
              "estimate^2 / measured " + ", ".join(f"{r:.2f} (sd {sd:.2f})" for r, sd, _ in figures)
              + "; a constant estimate's " + ", ".join(f"{c:.2f}" for _, _, c in figures))
    for q, (ratio, _, _) in enumerate(figures):
        assert 0.5 <= ratio <= 2, (name, q, ratio)
