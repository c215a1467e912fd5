"""Snell's benchmark: `make bench` runs this through tests/bench/run.sh.

    python -m harness.bench [--build DIR] [--out DIR] [--parts trade,throughput,peer,service] [--smoke]

Parts (issue 6; `refs` alone only builds the cached references, `report` only
rewrites summary.md from results/parts/): trade (references, PT and PM sweeps, equal-time table),
pmbias (the photon mapper's bias against pt at each quality preset, issue 13),
throughput (renderer vs raw Embree ceiling, PM rates, peak RSS with triangle
count), peer (Mitsuba 3 vs Snell on the Cornell box), service (worker scaling
and overhead), queue (simulated workers against one and two coordinators).
Every figure is a ratio to a baseline measured in the same run.
--smoke renders tiny images at tiny budgets (the `make test` smoke run)."""
import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from . import analysis, report
from .metrics import EPS
from .common import EXAMPLES, REPO, Env, machine, scene_variant
from .refs import reference
from .sweep import sweep_scene, write_csv

PARTS = ("trade", "pmbias", "throughput", "peer", "service", "queue", "api", "viewer")


def part_trade(env: Env, results: dict) -> None:
    results["trade"] = {}
    names = EXAMPLES[:1] if env.smoke else EXAMPLES
    for name in names:
        scene = scene_variant(name, env.work, 24, 24) if env.smoke else scene_variant(name, env.work)
        ref = reference(env, name, scene)
        rows = sweep_scene(env, name, scene, ref)
        write_csv(env.out / f"sweep_{name}.csv", rows)
        meta = {k: v for k, v in ref["meta"].items() if k not in ("pt", "pm")}
        meta["noise_relmse"] = float(np.mean(ref["pt"]["variance"] / (ref["pt"]["rgb"] ** 2 + EPS)))
        results["trade"][name] = {"rows": rows, "equal_time": analysis.equal_time(rows), "reference": meta}


def part_refs(env: Env, results: dict) -> None:
    """Only build (or find cached) the references that trade and peer use."""
    from .peer import reference_scene
    for name in EXAMPLES[:1] if env.smoke else EXAMPLES:
        reference(env, name, scene_variant(name, env.work, 24, 24) if env.smoke else scene_variant(name, env.work))
    reference(env, "cornell-depth8", *reference_scene(env))


def part_pmbias(env: Env, results: dict) -> None:
    from . import pm_bias
    env.say("pmbias: the photon mapper against pt at each preset")
    results["pmbias"] = out = pm_bias.measure(env)
    write_csv(env.out / "pm_bias.csv", out["rows"], list(out["rows"][0].keys()))


def part_throughput(env: Env, results: dict) -> None:
    from . import throughput
    names = EXAMPLES[:1] if env.smoke else EXAMPLES
    scenes = {n: (scene_variant(n, env.work, 32, 32) if env.smoke else scene_variant(n, env.work)) for n in names}
    meshes = {} if env.smoke else {f"torus-{k}": throughput.mesh_scene(env, k) for k in throughput.MESH_SIZES}
    env.say("throughput: renderer against the raw Embree ceiling")
    ceiling = throughput.renderer_vs_ceiling(env, {**scenes, **({"torus-1M": meshes["torus-1M"]} if meshes else {})})
    env.say("throughput: photon mapper")
    pm = throughput.photon_rates(env, scenes)
    env.say("memory: peak RSS")
    mem = throughput.memory(env, {**scenes, **meshes})
    results["throughput"] = {"ceiling": ceiling, "pm": pm, "memory": mem}
    write_csv(env.out / "throughput.csv", ceiling, list(ceiling[0].keys()))
    write_csv(env.out / "photon_rates.csv", pm, list(pm[0].keys()))
    write_csv(env.out / "memory.csv", mem, list(dict.fromkeys(k for r in mem for k in r)))


def part_peer(env: Env, results: dict) -> None:
    from . import peer
    env.say("peer: Mitsuba 3 against Snell on the Cornell box")
    out = peer.compare(env)
    results["peer"] = out
    if "rows" in out:
        write_csv(env.out / "peer_cornell.csv", out["rows"], [k for k in out["rows"][0] if k != "image"])


def part_service(env: Env, results: dict) -> None:
    from . import service
    env.say("service: worker scaling and overhead")
    out = service.scaling(env)
    results["service"] = out
    if out.get("rows"):
        write_csv(env.out / "service_scaling.csv", out["rows"], list(out["rows"][0].keys()))


def part_queue(env: Env, results: dict) -> None:
    from . import queue_sim
    env.say("queue: simulated workers against one and two coordinators")
    out = queue_sim.scaling(env)
    results["queue"] = out
    write_csv(env.out / "queue_scaling.csv", out["rows"], list(out["rows"][0].keys()))


def part_api(env: Env, results: dict) -> None:
    from . import api_load
    env.say("api: /healthz under a 50 MB upload, an inline mesh, a 2048^2 EXR read and 200 concurrent submits")
    results["api"] = api_load.load(env)


def part_viewer(env: Env, results: dict) -> None:
    from . import viewer
    env.say("viewer: two 1024x1024 renders updating")
    out = viewer.responsiveness(env)
    results["viewer"] = out
    write_csv(env.out / "viewer.csv", out["rows"], list(out["rows"][0].keys()))


def save_part(env: Env, part: str, results: dict) -> None:
    """results/parts/<part>.json: the part's figures with the date and machine they were measured on,
    so one part can be re-run (--parts X) and the summary still covers every part."""
    folder = env.out / "parts"
    folder.mkdir(exist_ok=True)
    data = {"date": results["date"], "machine": results["machine"], "seconds": results["timings"][part],
            "data": report.strip_images(results[part])}
    (folder / f"{part}.json").write_text(json.dumps(data, indent=1, default=str))


def merged_parts(env: Env, results: dict) -> dict:
    """This run's results plus the latest saved figures of the parts it did not run."""
    merged = dict(results)
    for path in sorted((env.out / "parts").glob("*.json")):
        part = path.stem
        if part in results:
            continue
        saved = json.loads(path.read_text())
        merged[part] = saved["data"]
        merged["timings"] = {**merged["timings"], part: saved["seconds"]}
        merged.setdefault("earlier_parts", {})[part] = saved["date"]
    return with_pm_rerun(env, merged)


def with_pm_rerun(env: Env, merged: dict) -> dict:
    """The service part's photon-mapping rows from the pm-only run (python -m
    harness.service, results/service_pm.json) when that run is the newer one."""
    path = env.out / "service_pm.json"
    service = merged.get("service")
    if not path.exists() or not service:
        return merged
    rerun = json.loads(path.read_text())
    service_date = merged.get("earlier_parts", {}).get("service", merged["date"])
    if rerun["machine"]["date"] <= service_date:
        return merged
    merged["service"] = {**service, "pm": rerun["rows"]}
    merged["pm_rerun"] = rerun["machine"]
    return merged


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", type=Path, default=REPO / "build")
    ap.add_argument("--out", type=Path, default=REPO / "tests" / "bench" / "results")
    ap.add_argument("--parts", default=",".join(PARTS))
    ap.add_argument("--smoke", action="store_true")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    env = Env(build=a.build.resolve(), out=a.out.resolve(), work=(a.out / "cache" / "work").resolve(), smoke=a.smoke)
    env.work.mkdir(parents=True, exist_ok=True)
    results = {"machine": machine(), "date": time.strftime("%Y-%m-%d %H:%M %Z"), "smoke": a.smoke, "timings": {}}
    env.say(f"snell bench on {results['machine']['cpu']} ({results['machine']['cores']} cores), {results['date']}")
    failed = False
    # --parts report: run nothing, rewrite summary.md from the saved parts.
    for part in [p for p in a.parts.split(",") if p not in ("", "report")]:
        start = time.perf_counter()
        env.say(f"== {part}")
        try:
            {"refs": part_refs, "trade": part_trade, "pmbias": part_pmbias, "throughput": part_throughput,
             "peer": part_peer,
             "service": part_service, "queue": part_queue, "api": part_api, "viewer": part_viewer}[part](env, results)
        except Exception as e:  # one part failing must not lose the others' results
            import traceback
            traceback.print_exc()
            results.setdefault("errors", {})[part] = repr(e)
            failed = True
        results["timings"][part] = time.perf_counter() - start
        env.say(f"== {part} took {results['timings'][part]:.0f} s")
        if part in results and part != "refs":
            save_part(env, part, results)
    if not env.smoke:
        results = merged_parts(env, results)
    for name, t in (results.get("trade") or {}).items():
        t["plot"] = analysis.plot_scene(env.out / f"sweep_{name}.png", name, t["rows"], t["equal_time"]["T"],
                                        t["reference"].get("noise_relmse"))
    summary = report.summary(results)
    (env.out / "summary.md").write_text(summary)
    (env.out / "results.json").write_text(json.dumps(report.strip_images(results), indent=1, default=str))
    print("\n" + report.console_table(results))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
