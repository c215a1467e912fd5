"""Part 3: Mitsuba 3 `path` against Snell `pt` on the Cornell box (256x256,
max_depth 8), both against one shared reference (Snell pt, max_depth 8, 1024 spp,
cached) and measured alternately in the same run: each budget is rendered by
Mitsuba and by Snell twice, interleaved, and the faster of the two counts.
Snell also renders 1 and 2 spp, so that its error curve reaches Mitsuba's
error at Mitsuba's smallest budget without extrapolation. For every Mitsuba
budget the figure is Mitsuba's time over the time Snell takes to reach
Mitsuba's relMSE there (issue 9 asks for >= 1 at every budget), and camera
paths/s at split=1 over Mitsuba's, path for path: at Mitsuba's rr_depth (5),
and beside it at Snell's default (8).
Time is CPU seconds of the render / 2 threads, the time on 2 dedicated cores,
measured the same way for both: the process's CPU around the render call alone
(Mitsuba: process_time() around mi.render; Snell: `snell-bench render`, the
CLI's render_image with getrusage around it, common.render_timed). Neither
counts process start-up, scene load or writing the image: the CLI's CPU less a
start-up measured at 1x1 pixel, as this part did before, counted the zip-
compressed EXR write of the 256x256 image (20-40 ms of CPU, about a fifth of a
4-spp render) as Snell's render time. Wall times are kept beside it. Mitsuba runs in
a subprocess (harness.mitsuba_run): an LLVM failure aborts its process, and the
harness then falls back from llvm_ad_rgb to scalar_rgb and says so."""
import glob
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from .analysis import time_to
from .common import Env, read_exr, render_timed, scene_variant
from .metrics import all_metrics, region_agreement
from .refs import reference

MAX_DEPTH = 8
# Mitsuba's path integrator at its default rr_depth; Snell at its own (8). The
# path-for-path row (split=1) also takes Mitsuba's, so both trace paths of the
# same length policy: at rr_depth 8 a Snell path at split 1 is 28% more rays.
MITSUBA_RR_DEPTH = 5
THREADS = 2
VARIANTS = ("llvm_ad_rgb", "scalar_rgb")


def fmt_ratio(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.2f}"


def llvm_library() -> str | None:
    """The newest libLLVM >= 16 (Dr.Jit needs 15+, and 15 fails instruction selection on AVX-512)."""
    found = []
    for path in glob.glob("/usr/lib/x86_64-linux-gnu/libLLVM*.so*") + glob.glob("/usr/lib/llvm-*/lib/libLLVM*.so*"):
        digits = "".join(ch if ch.isdigit() else " " for ch in Path(path).name).split()
        if digits and int(digits[0]) >= 16:
            found.append((int(digits[0]), path))
    return max(found)[1] if found else None


def mitsuba_available() -> bool:
    try:
        import mitsuba  # noqa: F401
        return True
    except ImportError:
        return False


def run_mitsuba(env: Env, scene: Path, out: Path, spp: int, variant: str) -> dict:
    child = dict(os.environ)
    lib = llvm_library()
    if lib and "DRJIT_LIBLLVM_PATH" not in child:
        child["DRJIT_LIBLLVM_PATH"] = lib
    p = subprocess.run([sys.executable, "-m", "harness.mitsuba_run", str(scene), str(out), "--variant", variant,
                        "--spp", str(spp), "--max-depth", str(MAX_DEPTH), "--rr-depth", str(MITSUBA_RR_DEPTH)],
                       cwd=Path(__file__).parents[1],
                       env=child, capture_output=True, text=True, timeout=1800)
    if p.returncode != 0:
        raise RuntimeError(f"mitsuba {variant} exited {p.returncode}: {p.stderr.strip().splitlines()[:3]}")
    d = json.loads((out / "mitsuba.json").read_text())
    d["image"] = np.load(out / f"mitsuba-{spp}.npy").astype(np.float64)
    d["llvm"] = child.get("DRJIT_LIBLLVM_PATH")
    return d


def reference_scene(env: Env) -> tuple[Path, dict]:
    """The Cornell box at the comparison's size and the shared reference's recipe."""
    size = 32 if env.smoke else 256
    scene = scene_variant("cornell", env.work / "peer", size, size)
    return scene, {"pt": {"spp": 64 if env.smoke else 1024, "params": {"max_depth": MAX_DEPTH}}}


def compare(env: Env) -> dict:
    if not mitsuba_available():
        env.say("  mitsuba is not installed (deploy/bench_setup.sh installs it): part 3 skipped")
        return {"skipped": "mitsuba not installed"}
    work = env.work / "peer"
    work.mkdir(parents=True, exist_ok=True)
    scene, ref_recipe = reference_scene(env)
    size = 32 if env.smoke else 256
    ref = reference(env, "cornell-depth8", scene, ref_recipe)
    budgets = [4, 16] if env.smoke else [4, 16, 64, 256]
    snell_only = [] if env.smoke else [1, 2]
    rounds = 1 if env.smoke else 2
    variant, errors = None, []
    for v in VARIANTS:
        try:
            run_mitsuba(env, scene, work / "probe", 4, v)
            variant = v
            break
        except (RuntimeError, subprocess.TimeoutExpired) as e:
            errors.append(f"{v}: {e}")
            env.say(f"  mitsuba {v} failed, falling back: {e}")
    if variant is None:
        return {"skipped": "; ".join(errors)}
    rows = []
    for spp in snell_only + budgets:
        best = {}

        def keep(label: str, seconds: float, wall: float, image, **extra) -> None:
            if label not in best or seconds < best[label]["seconds"]:
                best[label] = {"seconds": seconds, "wall_seconds": wall, "image": image, **extra}

        for rnd in range(rounds):
            if spp in budgets:
                m = run_mitsuba(env, scene, work / f"m{spp}-{rnd}", spp, variant)
                mr = m["renders"][0]
                keep("mitsuba", mr["cpu_seconds"] / THREADS, mr["seconds"], m["image"], info=m)
            for label, params in (("snell", {"max_depth": MAX_DEPTH}),
                                  ("snell split=1", {"max_depth": MAX_DEPTH, "split": 1}),
                                  ("snell split=1 rr_depth=5", {"max_depth": MAX_DEPTH, "split": 1,
                                                                "rr_depth": MITSUBA_RR_DEPTH})):
                exr = work / f"s{spp}-{rnd}.exr"
                s = render_timed(env, scene, spp, exr, threads=THREADS, seed=100 + spp + rnd, params=params)
                keep(label, s["cpu_seconds"] / THREADS, s["seconds"], read_exr(exr)["rgb"])
        for label, b in best.items():
            metrics = all_metrics(b["image"], ref["pt"], with_flip=not env.smoke)
            rows.append({"renderer": label, "spp": spp, "seconds": b["seconds"], "wall_seconds": b["wall_seconds"],
                         "paths_per_second": size * size * spp / b["seconds"], **metrics,
                         "efficiency": 1.0 / (metrics["relmse"] * b["seconds"])})
            env.say(f"  {label:14s} {spp:4d} spp: {b['seconds']:.2f} s ({b['wall_seconds']:.2f} s wall), "
                    f"{rows[-1]['paths_per_second'] / 1e6:.2f} Mpaths/s, relMSE {metrics['relmse']:.3g}")
        if spp == budgets[-1]:
            final_mitsuba = best["mitsuba"]
    info = final_mitsuba["info"]
    # Time for each renderer to reach the relMSE Mitsuba reaches at each of its budgets.
    curve = lambda label: sorted((r["seconds"], r["relmse"]) for r in rows if r["renderer"] == label)  # noqa: E731
    per_budget = []
    for r in (r for r in rows if r["renderer"] == "mitsuba"):
        t_s = time_to(curve("snell"), r["relmse"])
        t_s1 = time_to(curve("snell split=1"), r["relmse"])
        s1 = next(x for x in rows if x["renderer"] == "snell split=1" and x["spp"] == r["spp"])
        path_for_path = next(x for x in rows if x["renderer"] == "snell split=1 rr_depth=5" and x["spp"] == r["spp"])
        per_budget.append({"spp": r["spp"], "target_relmse": r["relmse"], "mitsuba_seconds": r["seconds"],
                           "snell_seconds": t_s, "snell_split1_seconds": t_s1,
                           "time_ratio": r["seconds"] / t_s if t_s else None,
                           "time_ratio_split1": r["seconds"] / t_s1 if t_s1 else None,
                           "paths_ratio_split1_default_rr": s1["paths_per_second"] / r["paths_per_second"],
                           "paths_ratio_split1": path_for_path["paths_per_second"] / r["paths_per_second"]})
    target = min(e for _, e in curve("mitsuba"))
    t_m = time_to(curve("mitsuba"), target)
    t_s = time_to(curve("snell"), target)
    t_s1 = time_to(curve("snell split=1"), target)
    agree = region_agreement({"rgb": final_mitsuba["image"], "variance": np.zeros_like(final_mitsuba["image"])},
                             ref["pt"])
    out = {"variant": variant, "mitsuba": info["mitsuba"], "drjit": info["drjit"], "llvm": info.get("llvm"),
           "fallback_errors": errors, "size": size, "max_depth": MAX_DEPTH, "rows": rows,
           "target_relmse": target, "mitsuba_seconds": t_m, "snell_seconds": t_s, "snell_split1_seconds": t_s1,
           "time_ratio": (t_m / t_s) if t_m and t_s else None,
           "time_ratio_split1": (t_m / t_s1) if t_m and t_s1 else None,
           "jit_first_render_seconds": info["first_render_seconds"], "agreement": agree,
           "per_budget": per_budget,
           "min_time_ratio": min((b["time_ratio"] for b in per_budget if b["time_ratio"]), default=None),
           "min_paths_ratio_split1": min(b["paths_ratio_split1"] for b in per_budget)}
    env.say(f"  to relMSE {target:.3g}: mitsuba {t_m:.2f} s, snell {t_s:.2f} s -> snell {out['time_ratio']:.2f}x faster")
    for b in per_budget:
        env.say(f"  at mitsuba's {b['spp']} spp: time ratio {fmt_ratio(b['time_ratio'])}, split=1 paths/s ratio "
                f"{b['paths_ratio_split1']:.2f} at Mitsuba's rr_depth ({b['paths_ratio_split1_default_rr']:.2f} at "
                "Snell's)")
    return out
