"""Converged references, one per example scene, cached by scene hash.

The reference is the path tracer (unbiased) at a high spp with a seed no sweep
uses; the photon mapper at many passes is rendered beside it, and the two must
agree region by region (metrics.region_agreement) before the reference is used.
Both EXRs and the check are cached under results/cache/references/<hash>/, the
hash covering the scene, its meshes and the recipe, so a changed scene or recipe
builds anew and an unchanged one is reused by every later `make bench`."""
import json
import time
from pathlib import Path

from .common import Env, read_exr, render, scene_hash
from .metrics import region_agreement

REFERENCE_SEED = 9_000_001
# Region means must agree this well (PM keeps a small density-estimation bias).
AGREE_MEAN_REL, AGREE_MAX_REL = 0.03, 0.10


def recipe(env: Env, scene_name: str) -> dict:
    if env.smoke:
        return {"pt": {"spp": 64, "params": {}}, "pm": {"passes": 8, "params": {"photons_per_pass": 5000}}}
    return {"pt": {"spp": 1024, "params": {}}, "pm": {"passes": 64, "params": {}}}


def reference(env: Env, scene_name: str, scene_path: Path, recipe_override: dict | None = None) -> dict:
    """The cached reference of a scene file: {'pt': exr, 'pm': exr, 'check': {...}, 'dir': Path}."""
    r = recipe_override or recipe(env, scene_name)
    key = scene_hash(scene_path, json.dumps(r, sort_keys=True))
    folder = env.cache / "references" / f"{scene_name}-{key}"
    meta_path = folder / "reference.json"
    if meta_path.exists():
        meta = json.loads(meta_path.read_text())
        env.say(f"  reference {scene_name}: cached ({folder.name})")
    else:
        folder.mkdir(parents=True, exist_ok=True)
        start = time.perf_counter()
        meta = {"scene": scene_name, "hash": key, "recipe": r, "made": time.strftime("%Y-%m-%d %H:%M")}
        for integrator in ("pt", "pm") if "pm" in r else ("pt",):
            units = r[integrator]["spp" if integrator == "pt" else "passes"]
            meta[integrator] = render(env, scene_path, integrator, units, folder / f"{integrator}.exr", threads=2,
                                      seed=REFERENCE_SEED, params=r[integrator]["params"])
            meta[integrator].pop("build", None)
        if "pm" in r:
            meta["check"] = region_agreement(read_exr(folder / "pt.exr"), read_exr(folder / "pm.exr"))
            meta["check"]["agree"] = (meta["check"]["mean_rel_diff"] <= AGREE_MEAN_REL
                                      and meta["check"]["max_rel_diff"] <= AGREE_MAX_REL)
        meta["seconds"] = time.perf_counter() - start
        meta_path.write_text(json.dumps(meta, indent=1))
        env.say(f"  reference {scene_name}: built in {meta['seconds']:.0f} s ({folder.name})")
    out = {"pt": read_exr(folder / "pt.exr"), "meta": meta, "dir": folder}
    if (folder / "pm.exr").exists():
        out["pm"] = read_exr(folder / "pm.exr")
    return out
