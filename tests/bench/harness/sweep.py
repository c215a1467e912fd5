"""Part 1: error against time. Renders every configuration of a small grid at
increasing budgets and records wall time (the render's own, without scene load)
and every metric against the scene's reference.

The grid is one factor at a time around the defaults, plus one combination,
so `make bench` stays well under an hour on 2 cores:
  PT: split {1, 2, 4, 8, 16} x rr_depth {3, 5, 8} x max_depth {5, 8, 12}, spp {2, 8, 32}
  PM: photons/pass {25k, 100k, 400k} x radius {1%, 2%, 4%} of the bounding radius x alpha {0.5, 0.667, 0.8},
      passes {2, 8, 32} (+128 for the defaults)

Time is CPU time: the render process's user + system seconds (wait4) less the
same process's start-up, scene load and EXR write (a 1x1 render of the scene),
divided by the 2 render threads, i.e. the wall time on 2 dedicated cores. The
machine is shared, and wall time under other people's builds varied by 2x
between identical renders, while CPU time does not; the wall time of the
render (the stats record's `seconds`) is kept in the CSV as wall_seconds.
"""
import csv
from pathlib import Path

from .common import Env, bench_info, read_exr, render, startup_cpu

THREADS = 2
from .metrics import all_metrics, flip_available

PT_CONFIGS = [
    ("default", {}),
    ("split=1", {"split": 1}), ("split=2", {"split": 2}), ("split=8", {"split": 8}), ("split=16", {"split": 16}),
    ("rr_depth=3", {"rr_depth": 3}), ("rr_depth=8", {"rr_depth": 8}),
    ("max_depth=5", {"max_depth": 5}), ("max_depth=8", {"max_depth": 8}),
    ("split=8,rr_depth=3", {"split": 8, "rr_depth": 3}),
]
PM_CONFIGS = [  # radius as a factor of the bounding radius; None: the default (2%)
    ("default", {}, None),
    ("photons=25k", {"photons_per_pass": 25000}, None), ("photons=400k", {"photons_per_pass": 400000}, None),
    ("radius=1%", {}, 0.01), ("radius=4%", {}, 0.04),
    ("alpha=0.5", {"alpha": 0.5}, None), ("alpha=0.8", {"alpha": 0.8}, None),
]
PT_DEFAULTS = {"split": 4, "rr_depth": 5, "max_depth": 12}
PM_DEFAULTS = {"photons_per_pass": 100000, "radius_factor": 0.02, "alpha": 0.6667, "max_depth": 12}
COLUMNS = ["scene", "integrator", "config", "split", "rr_depth", "max_depth", "photons_per_pass", "radius_factor",
           "radius", "alpha", "units", "seconds", "wall_seconds", "cpu_seconds", "camera_paths", "rays", "relmse", "relmse_raw", "rmse", "smape",
           "flip", "efficiency", "est_relmse", "avg_relmse", "est_ratio"]


def grid(env: Env) -> tuple[list, list, list, list]:
    if env.smoke:
        return (PT_CONFIGS[:2], [1, 4, 16], [("default", {"photons_per_pass": 5000}, None)], [1, 4])
    return PT_CONFIGS, [2, 8, 32], PM_CONFIGS, [2, 8, 32]


def sweep_scene(env: Env, name: str, scene: Path, ref: dict) -> list[dict]:
    pt_configs, pt_budgets, pm_configs, pm_budgets = grid(env)
    # The bounding radius (snell-bench info) only for configurations that set the radius.
    radius = bench_info(env, scene)["radius"] if any(f is not None for _, _, f in pm_configs) else None
    startup = startup_cpu(env, scene)
    with_flip = flip_available() and not env.smoke
    rows = []
    work = env.work / "sweep"
    work.mkdir(parents=True, exist_ok=True)

    def run(integrator: str, config: str, params: dict, units: int, row: dict) -> None:
        exr = work / f"{name}-{integrator}-{len(rows)}.exr"
        stats = render(env, scene, integrator, units, exr, threads=THREADS, seed=1 + len(rows), params=params)
        image = read_exr(exr)
        m = all_metrics(image["rgb"], ref["pt"], with_flip)
        est = estimate_against(image, ref["pt"])
        exr.unlink()
        exr.with_suffix(".stats.json").unlink()
        t = max(stats["cpu_seconds"] - startup, 1e-3) / THREADS
        row.update(scene=name, integrator=integrator, config=config, units=units, seconds=t,
                   wall_seconds=stats["seconds"], cpu_seconds=stats["cpu_seconds"],
                   camera_paths=stats["camera_paths"], rays=stats["rays"], **m, **est,
                   efficiency=1.0 / (m["relmse"] * t) if m["relmse"] > 0 and t > 0 else float("nan"))
        rows.append(row)

    for config, params in pt_configs:
        budgets = pt_budgets
        for spp in budgets:
            run("pt", config, params, spp, {**PT_DEFAULTS, **params})
        env.say(f"  {name} pt {config:20s} relMSE {rows[-1]['relmse']:.3g} at {rows[-1]['seconds']:.2f} s "
                f"(eff {rows[-1]['efficiency']:.3g})")
    for config, params, factor in pm_configs:
        p = dict(params)
        if factor is not None:
            p["radius"] = round(factor * radius, 6)
        for passes in pm_budgets + ([128] if config == "default" and not env.smoke else []):
            run("pm", config, p, passes, {**PM_DEFAULTS, **params, "radius_factor": factor or 0.02,
                                          "radius": (factor or 0.02) * radius if radius else None,
                                          "max_depth": 12})
        env.say(f"  {name} pm {config:20s} relMSE {rows[-1]['relmse']:.3g} at {rows[-1]['seconds']:.2f} s "
                f"(eff {rows[-1]['efficiency']:.3g})")
    return rows


def estimate_against(image: dict, ref: dict) -> dict:
    """The render's own error estimate (its EXR's snell:rel_error, from independent
    replicas) against its measured error on the same definition (relMSE of the
    per-pixel channel average, the reference's own estimate subtracted): est_ratio
    near 1 is an honest estimate; pm's is the variance only, so its ratio shows the bias."""
    from snell_service.queue.estimate import rel_mse
    measured = rel_mse(image["rgb"], ref["rgb"]) - ref.get("meta", {}).get("snell:rel_error", 0.0) ** 2
    estimate = image.get("meta", {}).get("snell:rel_error", float("nan")) ** 2
    return {"est_relmse": estimate, "avg_relmse": measured,
            "est_ratio": estimate / measured if measured > 0 else float("nan")}


def write_csv(path: Path, rows: list[dict], columns: list[str] = COLUMNS) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in columns})
