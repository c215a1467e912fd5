"""Part pmbias: the photon mapper's bias at each quality preset (issue 13).

For every scene in renderer/scenes, pm at each preset's passes and params
(service/coordinator/snell_service/presets.py, the one place they are set)
against a converged path-traced reference (unbiased): the worst region of a
4x4 grid, |PM/PT - 1|, and the image means, PM/PT - 1. Regions under 1% of
the brightest are left out (nothing there to be biased), as in
tests/renderer/test_pm_bias.cpp, which checks the final preset in make test.

pm's own noise is in those figures too, more at 1 pass than at 64: pm is
rendered with several seeds, and its standard errors (from their spread) and
the reference's are reported beside the bias, so that a figure can be read as
bias only where it is several of them. Half the scenes' resolution: the bias
is a property of the scene's regions (the radius is a fraction of the scene),
and 4x fewer pixels keep the part to minutes."""
import importlib.util
import time
from pathlib import Path

import numpy as np

from .common import REPO, SCENES, Env, read_exr, render, scene_size, scene_variant
from .refs import reference

GRID = 4
DIM = 0.01  # regions under this fraction of the brightest are not compared
TARGET_REGION, TARGET_MEAN = 0.02, 0.003  # issue 13, at the final preset
REF_SPP = 512
SEED_BASE = 7_000_001


def presets() -> dict:
    """PRESETS of the coordinator, loaded from its file (no service dependencies needed)."""
    path = REPO / "service" / "coordinator" / "snell_service" / "presets.py"
    spec = importlib.util.spec_from_file_location("snell_presets", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.PRESETS


# The remedy measured beside the presets, at the final preset's budget: the
# kernel over its whole disc (boundary_correction=false, photon_kernel.h), one
# seed (its noise is the final preset's, beside it).
REMEDIES = ({"boundary_correction": "false"},)
# Seeds per preset: enough for a standard error of the bias figure; the
# final budget's images dominate the part's time.
SEEDS = {"draft": 4, "preview": 2, "final": 2}


def configurations(table: dict) -> list[tuple[str, dict]]:
    """(label, {'budget', 'params'}) for each preset, then the remedies at the final preset."""
    out = [(name, budgets["pm"]) for name, budgets in table.items()]
    final = table["final"]["pm"]
    for extra in REMEDIES:
        label = "final, " + ", ".join(f"{k}={v}" for k, v in extra.items())
        out.append((label, {"budget": final["budget"], "params": {**final.get("params", {}), **extra}}))
    return out


def scene_names() -> list[str]:
    return sorted(p.stem for p in SCENES.glob("*.json"))


def region_means(rgb: np.ndarray) -> np.ndarray:
    """Channel-averaged means of a GRID x GRID grid of regions, row-major."""
    h, w, _ = rgb.shape
    lum = rgb.mean(axis=2)
    return np.array([lum[gy * h // GRID:(gy + 1) * h // GRID, gx * w // GRID:(gx + 1) * w // GRID].mean()
                     for gy in range(GRID) for gx in range(GRID)])


def region_standard_errors(variance: np.ndarray) -> np.ndarray:
    """Standard errors of region_means from per-pixel variances of the mean (pt: pixels are independent)."""
    h, w, _ = variance.shape
    var = variance.mean(axis=2) / 3  # of the channel mean, channels taken as independent (an upper bound is fine)
    out = []
    for gy in range(GRID):
        for gx in range(GRID):
            block = var[gy * h // GRID:(gy + 1) * h // GRID, gx * w // GRID:(gx + 1) * w // GRID]
            out.append(np.sqrt(block.sum()) / block.size)
    return np.array(out)


def compare(pt: dict, pm_images: list[np.ndarray]) -> dict:
    ref, ref_se = region_means(pt["rgb"]), region_standard_errors(pt["variance"])
    runs = np.array([region_means(x) for x in pm_images])
    means = np.array([x.mean() for x in pm_images])
    # With one seed there is no spread to take a standard error from: NaN, shown as '–'.
    spread = runs.std(axis=0, ddof=1) if len(runs) > 1 else np.full(runs.shape[1], np.nan)
    pm, pm_se = runs.mean(axis=0), spread / np.sqrt(len(runs))
    lit = ref >= DIM * ref.max()
    rel = pm[lit] / ref[lit] - 1
    worst = int(np.argmax(np.abs(rel)))
    ref_mean = pt["rgb"].mean()
    return {"worst_region": float(np.abs(rel)[worst]), "worst_region_signed": float(rel[worst]),
            "worst_region_index": int(np.flatnonzero(lit)[worst]),
            "mean": float(means.mean() / ref_mean - 1),
            "pm_region_noise": float(np.max(pm_se[lit] / ref[lit])) if len(runs) > 1 else None,
            "pm_mean_noise": float(means.std(ddof=1) / np.sqrt(len(means)) / ref_mean) if len(means) > 1 else None,
            "pt_region_noise": float(np.max(ref_se[lit] / ref[lit])),
            "regions_compared": int(lit.sum())}


def measure(env: Env) -> dict:
    table = presets()
    rows = []
    names = scene_names()[:1] if env.smoke else scene_names()
    for name in names:
        w, h = scene_size(SCENES / f"{name}.json")
        w, h = (24, 24) if env.smoke else (w // 2, h // 2)
        scene = scene_variant(name, env.work, w, h)
        ref = reference(env, f"{name}-pmbias", scene,
                        {"pt": {"spp": 64 if env.smoke else REF_SPP, "params": {}}})
        for preset, pm in configurations(table):
            passes = pm["budget"]["passes"]
            seeds = 2 if env.smoke else SEEDS.get(preset, 1)
            start = time.perf_counter()
            images = []
            for s in range(seeds):
                out = env.work / f"pmbias-{name}-{preset.replace(', ', '-').replace('=', '-')}-{s}.exr"
                params = dict(pm.get("params", {}))
                if env.smoke:
                    params.setdefault("photons_per_pass", 5000)
                render(env, scene, "pm", passes, out, threads=2, seed=SEED_BASE + s, params=params)
                images.append(read_exr(out)["rgb"])
            row = {"scene": name, "preset": preset, "passes": passes, "seeds": seeds, "width": w, "height": h,
                   "ref_spp": ref["meta"]["recipe"]["pt"]["spp"], **compare(ref["pt"], images),
                   "seconds_per_image": (time.perf_counter() - start) / seeds}
            env.say(f"  {name} {preset} ({passes} passes x {seeds} seeds): worst region "
                    f"{100 * row['worst_region']:.2f}%, mean {100 * row['mean']:+.3f}%")
            rows.append(row)
    return {"rows": rows, "grid": GRID}


def percent(x: float | None, digits: int) -> str:
    return "–" if x is None else f"{100 * x:.{digits}f}%"


def report_section(part: dict) -> list[str]:
    rows = part.get("rows") or []
    if not rows:
        return []
    out = ["## 1b. Photon-mapping bias at each preset", "",
           f"pm at each preset's passes and params (presets.py) against Snell pt at {rows[0]['ref_spp']} spp "
           f"(unbiased), every scene in renderer/scenes at half its resolution (size): the worst of a {GRID}x{GRID} grid of "
           f"regions, |PM/PT - 1| (regions under {100 * DIM:g}% of the brightest left out), and the image mean, "
           "PM/PT - 1. pm's noise is part of those figures: its standard errors (from the spread over the seeds, "
           "worst region and mean) and the reference's are given beside them, so a figure is bias where it is "
           f"several of them. Targets at final (issue 13): worst region <= {100 * TARGET_REGION:g}%, mean within "
           f"{100 * TARGET_MEAN:g}%. The last row of each scene is the kernel over its whole disc at the final "
           "preset's budget (boundary_correction=false; the normal, plane and path-length rules still apply; one "
           "seed, so no standard error: the final row's is its size).",
           ""]
    body = []
    for r in rows:
        body.append([r["scene"], f"{r['width']}x{r['height']}", r["preset"], r["passes"], r["seeds"], f"{100 * r['worst_region_signed']:+.2f}%",
                     r["worst_region_index"], f"{100 * r['mean']:+.3f}%",
                     percent(r["pm_region_noise"], 2) + " / " + percent(r["pm_mean_noise"], 3),
                     f"{100 * r['pt_region_noise']:.2f}%", f"{r['seconds_per_image']:.1f}"])
    out += [f"| scene | size | preset | passes | seeds | worst region PM/PT - 1 | region (row-major) | mean PM/PT - 1 | "
            "pm noise (region / mean) | pt noise (region) | s per pm image |", "|" + "---|" * 11]
    out += ["| " + " | ".join(str(c) for c in b) + " |" for b in body]
    return out + [""]


def target_row(part: dict) -> list | None:
    final = [r for r in (part or {}).get("rows", []) if r["preset"] == "final"]  # the preset as users get it
    if not final:
        return None
    region = max(r["worst_region"] for r in final)
    mean = max(abs(r["mean"]) for r in final)
    ok = region <= TARGET_REGION and mean <= TARGET_MEAN
    return [f"pm at the final preset: worst 4x4 region |PM/PT - 1| <= {100 * TARGET_REGION:g}%, image mean within "
            f"{100 * TARGET_MEAN:g}%, every scene", f"worst region {100 * region:.2f}%, worst mean {100 * mean:.3f}% "
            f"over {len(final)} scenes", "yes" if ok else "no"]
