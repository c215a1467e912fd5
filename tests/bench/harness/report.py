"""summary.md, the console table, and the preset recommendation."""
import math

import numpy as np

from . import pm_bias
from .metrics import EPS

PRESET_TARGETS = {"draft": 0.1, "preview": 0.01, "final": 0.001}  # relMSE
PRESET_MARGIN = 1.1  # a configuration replaces the defaults in presets only when it is 10% more efficient


def strip_images(obj):
    if isinstance(obj, dict):
        return {k: strip_images(v) for k, v in obj.items() if k != "image"}
    if isinstance(obj, list):
        return [strip_images(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return None
    return obj


def fmt(v, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def table(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(fmt(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def units_for(rows: list[dict], target: float) -> float | None:
    """Budget (spp or passes) at which a configuration reaches `target`, by a
    power-law fit of relMSE against budget over its points; None if it levels off."""
    pts = [(r["units"], r["relmse"]) for r in rows if r["relmse"] > 0]
    if len(pts) < 2:
        return None
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    b, a = np.polyfit(x, y, 1)
    if b > -0.3:
        return None
    return float(math.exp((math.log(target) - a) / b))


def presets(trade: dict) -> dict:
    """Per preset and integrator: the budget each scene needs for the preset's relMSE with
    the integrator's best configuration over all scenes (config_ranking), and the
    recommendation: the median over scenes, as a power of two, at least 1."""
    out = {}
    best = {}
    for i in ("pt", "pm"):
        ranked = config_ranking(trade, i)
        top = ranked[0] if ranked else ("default", 1.0, {})
        best[i] = top[0] if top[1] >= PRESET_MARGIN else "default"
    for preset, target in PRESET_TARGETS.items():
        out[preset] = {"target_relmse": target}
        for integrator in ("pt", "pm"):
            per_scene = {}
            for scene, t in trade.items():
                noise = t["reference"].get("noise_relmse")
                rows = [r for r in t["rows"] if r["integrator"] == integrator and r["config"] == best[integrator]
                        and resolved(r, noise)]
                per_scene[scene] = {"config": best[integrator], "units": units_for(rows, target)}
            vals = [v["units"] for v in per_scene.values() if v["units"]]
            pow2 = lambda v: max(1, 2 ** round(math.log2(v)))  # noqa: E731
            rec = pow2(float(np.median(vals))) if vals else None
            out[preset][integrator] = {"config": best[integrator], "per_scene": per_scene, "recommended": rec,
                                       "max": pow2(max(vals)) if vals else None}
    return out


def common_budget(rows: list[dict], integrator: str) -> int:
    """The largest budget every configuration of the integrator was rendered at."""
    by: dict[str, set] = {}
    for x in rows:
        if x["integrator"] == integrator:
            by.setdefault(x["config"], set()).add(x["units"])
    return max(set.intersection(*by.values())) if by else 0


RESOLVED = 1.5  # a relMSE counts only where the raw value is this many times the reference's own noise


def resolved(row: dict, noise: float | None) -> bool:
    return noise is None or row["relmse_raw"] >= RESOLVED * noise


def at_common_budget(rows: list[dict], integrator: str) -> dict[str, dict]:
    units = common_budget(rows, integrator)
    return {x["config"]: x for x in rows if x["integrator"] == integrator and x["units"] == units}


def config_ranking(trade: dict, integrator: str) -> list[tuple[str, float, dict]]:
    """Configurations by the geometric mean over scenes of their efficiency relative
    to the integrator's defaults, at the budget all were rendered at: (config, mean, per scene)."""
    per: dict[str, dict[str, float]] = {}
    for scene, t in trade.items():
        noise = t["reference"].get("noise_relmse")
        tops = {c: x for c, x in at_common_budget(t["rows"], integrator).items() if resolved(x, noise)}
        base = tops.get("default", {}).get("efficiency")
        for config, r in tops.items():
            if base and r["efficiency"] > 0:
                per.setdefault(config, {})[scene] = r["efficiency"] / base
    ranked = [(c, float(np.exp(np.mean(np.log(list(v.values()))))), v) for c, v in per.items()]
    return sorted(ranked, key=lambda x: -x[1])


def targets(results: dict) -> list[list]:
    rows = []
    api = results.get("api") or {}
    if api.get("phases"):
        worst = max(api["phases"][p]["healthz_p99_ms"] for p in ("upload", "exr"))
        rows.append(["/healthz p99 under 100 ms under a 50 MB upload and a 2048^2 EXR read",
                     f"{worst:.1f} ms (idle {api['phases']['idle']['healthz_p99_ms']:.1f} ms)", "yes" if worst < 100 else "no"])
        rows.append(["200 concurrent submits: each accepted or 429, never 5xx",
                     f"{api['submits']['accepted']} accepted, {api['submits']['429']} x 429, "
                     f"{api['submits']['5xx']} x 5xx", "yes" if api["submits"]["5xx"] == 0 else "no"])
    peer = results.get("peer") or {}
    if peer.get("per_budget"):
        # Issue 9: must >= 1 at every budget the peer part measures, goal >= 2.
        ratios = [b["time_ratio"] for b in peer["per_budget"]]
        worst = min((r for r in ratios if r), default=None)
        rows.append(["PT reaches Mitsuba's relMSE on the Cornell box at least as fast, at every budget (goal 2x)",
                     f"Mitsuba {peer['variant']} time / Snell time = "
                     + ", ".join(f"{fmt(b['time_ratio'])} at {b['spp']} spp" for b in peer["per_budget"])
                     + " (need >= 1)", "yes" if worst and worst >= 1 and None not in ratios else "no"])
        paths = [b["paths_ratio_split1"] for b in peer["per_budget"]]
        rows.append(["camera paths/s at split=1 at least Mitsuba's, path for path (Mitsuba's rr_depth; goal 1.5x)",
                     f"Snell / Mitsuba = {min(paths):.2f}–{max(paths):.2f} over its budgets (need >= 1)",
                     "yes" if min(paths) >= 1 else "no"])
    tp = (results.get("throughput") or {}).get("ceiling") or []
    if tp:
        ex = [r for r in tp if not r["scene"].startswith("torus")]
        worst = min(ex, key=lambda r: r["fraction"])
        rows.append(["renderer rays/s at least the single-ray Embree rate on its own rays, each example scene "
                     "(goal 1.5x)",
                     f"{min(r['fraction'] for r in ex):.2f}–{max(r['fraction'] for r in ex):.2f}x (worst "
                     f"{worst['scene']} {worst['threads']}T)", "yes" if worst["fraction"] >= 1 else "no"])
        if "fraction_packet" in ex[0]:
            rows.append(["renderer rays/s over the packet ceiling (Embree's packet calls on the same rays; goal 0.6)",
                         f"{min(r['fraction_packet'] for r in ex):.2f}–{max(r['fraction_packet'] for r in ex):.2f}",
                         "yes" if min(r["fraction_packet"] for r in ex) >= 0.6 else "no"])
    uw = ((results.get("trade") or {}).get("underwater") or {}).get("equal_time")
    if uw and "pm_time_ratio" in uw:
        r = uw["pm_time_ratio"]
        rows.append(["underwater: PM reaches PT's equal-time error in at most 1/3 of the time",
                     f"PM time / PT time = {fmt(r)} (need <= 0.333)", "yes" if r and r <= 1 / 3 else "no"])
    bias = pm_bias.target_row(results.get("pmbias"))
    if bias:
        rows.append(bias)
    view = (results.get("viewer") or {}).get("rows") or []
    if view:
        v = view[0]
        # Responsive: frames keep within twice the idle frame interval (30 fps on a 60 Hz clock).
        ok = v["live_frame_p95_vs_idle"] <= 2 and v["drag_frame_p95_vs_idle"] <= 2
        rows.append([f"viewer responsive at {v['size']}^2 with two renders updating",
                     f"frame p95 {v['live_frame_p95_vs_idle']:.2f}x idle while tiles arrive, "
                     f"{v['drag_frame_p95_vs_idle']:.2f}x while dragging exposure (need <= 2)", "yes" if ok else "no"])
    svc = (results.get("service") or {}).get("rows") or []
    if svc:
        # Issue 12's terms: 2 workers x 1 thread over 1 x 1 at tiles 32 and 64, beside what
        # the same 2 cores gave the CLI (2 threads over 1) in the same run.
        two = [r for r in svc if r["layout"] == "2x1" and r["tile_size"] in (32, 64)] or \
            [r for r in svc if r["layout"] == "2x1"]
        sp = [r["speedup_over_1x1"] for r in two]
        cli = [r["cli_speedup_over_1t"] for r in two if r.get("cli_speedup_over_1t")]
        rows.append(["pt, 2 workers over 1 >= 1.9 (tiles " + ", ".join(str(r["tile_size"]) for r in two) + ")",
                     ", ".join(f"{r['speedup_over_1x1']:.2f}x" for r in two)
                     + (f" (the CLI's 2 threads over 1 on these cores, same run: {min(cli):.2f}–{max(cli):.2f}x)"
                        if cli else ""), "yes" if min(sp) >= 1.9 else "no"])
        for tile, bound in ((32, 1.05), (16, 1.15)):
            ov = [r["overhead_vs_cli"] for r in svc if r["tile_size"] == tile]
            if ov:
                rows.append([f"service end-to-end over the CLI at tile {tile} <= {bound} (every layout)",
                             f"{min(ov):.3f}–{max(ov):.3f}", "yes" if max(ov) <= bound else "no"])
        ft = [r["first_tile_visible_s"] for r in svc if r["first_tile_visible_s"] is not None]
        rows.append(["first tile visible within 1 s of submission", f"{min(ft):.3f}–{max(ft):.3f} s",
                     "yes" if max(ft) <= 1 else "no"])
    rows += cluster_targets(results)
    return rows


def cluster_targets(results: dict) -> list[list]:
    """Issue 12's rows: photon maps built once, PM scaling, coordinator CPU per task, two coordinators."""
    rows = []
    pm = [r for r in (results.get("service") or {}).get("pm") or [] if r["layout"] == "2x1"]
    if pm:
        maps = [r["photon_maps_per_pass"] for r in pm]
        sp = [r["speedup_over_1x1"] for r in pm]
        rows.append(["photon maps built per pass with 2 workers <= 1.2", f"{min(maps):.2f}–{max(maps):.2f}",
                     "yes" if max(maps) <= 1.2 else "no"])
        cli = [r["cli_speedup_over_1t"] for r in pm if r.get("cli_speedup_over_1t")]
        rows.append(["pm, 2 workers over 1 >= 1.85 (" + ", ".join(r["scene"] for r in pm) + ")",
                     ", ".join(f"{x:.2f}x" for x in sp)
                     + (" (the CLI's pm, 2 threads over 1, same run: " + ", ".join(f"{x:.2f}x" for x in cli) + ")"
                        if cli else ""), "yes" if min(sp) >= 1.85 else "no"])
    q = [r for r in (results.get("queue") or {}).get("rows") or [] if r.get("reports", "batched") == "batched"]
    if q:
        cpu = [r["coordinator_cpu_ms_per_task"] for r in q if r["coordinators"] == 1]
        floor = (results.get("queue") or {}).get("floor") or []
        rows.append(["coordinator CPU per task <= 0.5 ms (simulated workers, tiles 16-64)",
                     f"{min(cpu):.2f}–{max(cpu):.2f} ms"
                     + (" (moving a result's bytes alone, same run: " + ", ".join(
                         f"{f['floor_ms']:.2f} ms at tile {f['tile_size']}" for f in floor) + "; section 6)"
                        if floor else ""), "yes" if max(cpu) <= 0.5 else "no"])
        cap = [c for c in (results["queue"].get("capacity") or {}).values() if c.get("two_over_one")]
        if cap:
            two = [c["two_over_one"] for c in cap]
            busy = [c["machine_busy_two"] for c in cap if c.get("machine_busy_two") is not None]
            own = [c["two_over_one_own_cores"] for c in cap if c.get("two_over_one_own_cores")]
            measured = (f"{min(two):.2f}–{max(two):.2f}x over tile sizes, with both shared cores "
                        + (f"{100 * min(busy):.0f}–{100 * max(busy):.0f}% busy" if busy else "busy")
                        + " (simulators, coordinators and Redis)")
            if own:
                measured += f"; with a core each, Redis would limit it to {min(own):.2f}–{max(own):.2f}x (section 6)"
            rows.append(["two coordinators over one, simulated saturation tasks/s >= 1.7 (or the Redis limit shown)",
                         measured, "yes" if min(two) >= 1.7 else "no"])
    return rows


def pm_rerun_note(m: dict | None) -> str:
    if not m:
        return ""
    return (f" The service part's photon-mapping rows are from the pm-only run of {m['date']}"
            f" (python -m harness.service; commit {m['commit']}, {m['cpu']}, load average at start"
            f" {', '.join(f'{x:.1f}' for x in m['load_avg'])}).")


def summary(results: dict) -> str:
    m = results["machine"]
    out = [f"# Snell benchmark summary{' (smoke run)' if results.get('smoke') else ''}", "",
           f"Measured {results['date']} on {m['cpu']}, {m['cores']} cores, {m['memory_gb']} GB, {m['os']}; "
           f"commit {m['commit']}; load average at start {', '.join(f'{x:.1f}' for x in m['load_avg'])}. "
           "The machine is shared: every figure is a ratio to a baseline measured in the same run.", "",
           "Parts took " + ", ".join(f"{k} {v:.0f} s" for k, v in results["timings"].items()) + "."
           + ("".join(f" Part {k} is from the run of {d}." for k, d in results.get("earlier_parts", {}).items()))
           + pm_rerun_note(results.get("pm_rerun")),
           ""]
    out += ["## Targets", "", table(["target", "measured", "reached"], targets(results)), ""]
    trade = results.get("trade")
    if trade:
        out += ["## 1. Error against time", "",
                f"relMSE = mean((x-r)^2/(r^2+eps)), eps = {EPS:g}, per pixel and channel, with the reference's own "
                "noise term subtracted (harness/metrics.py); RMSE; SMAPE; FLIP (HDR, flip-evaluator) where installed. "
                "Efficiency = 1/(relMSE x seconds). Reference: Snell pt at high spp, checked against pm region by "
                "region, cached by scene hash. T is the default pt's time at 32 spp; 'at T' values are read off each "
                "configuration's log-log curve. CSV and plot per scene: sweep_<scene>.csv/.png.", ""]
        rows = []
        for scene, t in trade.items():
            eq = t["equal_time"]
            b = eq["best"]
            ref = t["reference"]
            chk = ref.get("check", {})
            rows.append([scene, f"{eq['T']:.2f}", fmt(eq["at_T"].get("pt:default")), b.get("pt", {}).get("config"),
                         fmt(b.get("pt", {}).get("relmse_at_T")), fmt(eq["at_T"].get("pm:default")),
                         b.get("pm", {}).get("config"), fmt(b.get("pm", {}).get("relmse_at_T")),
                         fmt(eq.get("pt_over_pm_relmse")), fmt(eq.get("pm_time_ratio")),
                         f"{100 * chk.get('mean_rel_diff', float('nan')):.1f}% / "
                         f"{100 * chk.get('max_rel_diff', float('nan')):.1f}% "
                         f"({'agree' if chk.get('agree') else 'DISAGREE'})", fmt(ref.get("noise_relmse"))])
        out += [table(["scene", "T (s)", "pt default relMSE@T", "best pt", "relMSE@T", "pm default relMSE@T",
                       "best pm", "relMSE@T", "PT/PM relMSE at equal time", "PM time to PT-default error / T",
                       "ref check PT vs PM (mean / max region diff)", "ref noise relMSE"], rows), "",
                "'ref noise relMSE' is the reference's own expected error, mean(var/(r^2+eps)): it is subtracted from "
                "every relMSE, and errors near it are not resolved (underwater: pm's best renders are).", ""]
        eff_rows = []
        for scene, t in trade.items():
            for integrator in ("pt", "pm"):
                tops = at_common_budget(t["rows"], integrator)
                base = tops.get("default", {}).get("efficiency")
                for config, top in tops.items():
                    eff_rows.append([scene, integrator, config, top["units"], f"{top['seconds']:.2f}",
                                     fmt(top["relmse"]), fmt(top["smape"]), fmt(top.get("flip")),
                                     fmt(top["efficiency"]), fmt(top["efficiency"] / base if base else None),
                                     fmt(top.get("est_ratio"))])
        out += ["Efficiency at the budget every configuration was rendered at (pt 32 spp, pm 32 passes), relative "
                "to the integrator's defaults:", "",
                table(["scene", "int.", "config", "spp/passes", "s", "relMSE", "SMAPE", "FLIP", "efficiency",
                       "vs default", "estimate / measured"], eff_rows), "",
                "'estimate / measured': the render's own relMSE estimate (from its independent replicas, as the "
                "service and the CLI report it) over its measured relMSE, both on the per-pixel channel average; "
                "near 1 is honest. pm's estimate is the variance only, so a ratio under 1 there is its bias."
                + ("" if any(r.get("est_ratio") is not None for t in trade.values() for r in t["rows"]) else
                   " None is in the stored trade figures (the part's run predates the column): run "
                   "`--parts trade` to fill it."), ""]
        rank_rows = []
        for integrator in ("pt", "pm"):
            for config, gm, per in config_ranking(trade, integrator):
                rank_rows.append([integrator, config, f"{gm:.2f}", ", ".join(f"{k} {v:.2f}" for k, v in per.items())])
        out += ["Defaults: each configuration's efficiency relative to the defaults, geometric mean over the scenes where "
                "both are resolved "
                "(pt 32 spp, pm 32 passes; above 1 is better than the current default):", "",
                table(["int.", "config", "geo-mean vs default", "per scene"], rank_rows), ""]
        p = presets(trade)
        results["presets"] = p
        prow = []
        for name, v in p.items():
            prow.append([name, v["target_relmse"], f"{v['pt']['recommended']} ({v['pt']['config']}; "
                         f"hardest scene {v['pt']['max']})",
                         ", ".join(f"{s} {fmt(x['units'], 2)}" for s, x in v["pt"]["per_scene"].items()),
                         f"{v['pm']['recommended']} ({v['pm']['config']}; hardest scene {v['pm']['max']})",
                         ", ".join(f"{s} {fmt(x['units'], 2)}" for s, x in v["pm"]["per_scene"].items())])
        out += ["Presets: the budget at which the best configuration over all scenes (first row of the ranking "
                "above) reaches the preset's relMSE on each scene (power-law fit of relMSE against budget over its "
                "points; '–' where it levels off above the target); recommended = median over scenes, as a power of "
                f"two. A configuration other than the defaults is used only when its geo-mean is >= {PRESET_MARGIN}. "
                f"Points whose raw relMSE is under {RESOLVED}x the reference's noise are left out of the ranking and "
                "the fits (unresolved).", "",
                table(["preset", "target relMSE", "pt spp", "pt spp per scene", "pm passes", "pm passes per scene"],
                      prow), ""]
    out += pm_bias.report_section(results.get("pmbias") or {})
    tp = results.get("throughput")
    if tp:
        out += ["## 2. Throughput against the ceiling", "",
                "The rays are those the renderer traces, recorded through its own batched loop (the RayLog hook) in "
                "the streams and the order it hands them to Embree, and replayed on a BVH built the same way over "
                "the same primitives, same threads, alternating with the renderer in one process (snell-bench "
                "throughput, median of 3, CPU seconds per thread). Single-ray ceiling: Bvh::intersect/occluded "
                "(rtcIntersect1/rtcOccluded1). Packet ceiling: Bvh::intersect_stream/occluded_stream on the same "
                "streams (the calls the renderer makes). One-path loop: the reference one-path-at-a-time loop "
                "(integrators/path_reference.h) on the same samples, i.e. the renderer before it was batched.", "",
                table(["scene", "threads", "renderer Mrays/s", "Mpaths/s", "single-ray ceiling Mrays/s (int / occ)",
                       "over single", "packet ceiling Mrays/s (int / occ)", "over packet", "over one-path loop",
                       "rays/path (renderer / recorded)", "shadow share", "path state KB", "2T/1T"],
                      [[r["scene"], r["threads"], r["renderer_mrays_s"], r["renderer_mpaths_s"],
                        f"{r['ceiling_mrays_s']:.2f} ({r['ceiling_intersect_mrays_s']:.2f} / "
                        f"{r['ceiling_occluded_mrays_s']:.2f})", f"{r['fraction']:.2f}",
                        f"{r['packet_ceiling_mrays_s']:.2f} ({r['packet_intersect_mrays_s']:.2f} / "
                        f"{r['packet_occluded_mrays_s']:.2f})", f"{r['fraction_packet']:.2f}",
                        f"{r['speedup_over_reference_loop']:.2f}",
                        f"{r['rays_per_path_renderer']:.2f} / {r['rays_per_path_recorded']:.2f}",
                        f"{100 * r['shadow_share']:.0f}%", f"{r['path_state_kb']:.0f}", r.get("scaling_2_over_1")]
                       for r in tp["ceiling"]]), "",
                "Photon mapper (2 threads, 4 passes at the defaults): photons traced per second of map build (wall), "
                "camera-path lookups per second of gather per thread, photon-map memory; and both per CPU second "
                "(the render's CPU time less start-up, split between build and gather as their wall times are), "
                "which the neighbours on a shared machine change less than wall time. The photon mapper does not run on the "
                "path tracer's batched loop: its profile leaves that loop too little to win "
                "(integrators/path_batch.h, 'The photon mapper').", "",
                table(["scene", "Mphotons/s traced", "Mphotons/s stored", "M lookups/s/thread", "Mphotons/CPU s",
                       "M lookups/CPU s", "map MB", "bytes/photon", "build share of time", "s/pass"],
                      [[r["scene"], r["traced_mphotons_s"], r["stored_mphotons_s"], r["gather_mlookups_s_per_thread"],
                        r.get("traced_mphotons_cpu_s"), r.get("gather_mlookups_cpu_s"),
                        r["photon_map_mb"], r["bytes_per_photon"], r["build_share"], r["seconds_per_pass"]]
                       for r in tp["pm"]]), "",
                "Peak RSS of `snell render` (wait4 ru_maxrss), per scene and integrator; torus-N are procedural "
                "meshes written at bench time.", "",
                table(["scene", "integrator", "triangles", "peak RSS MB", "vs cornell", "BVH MB", "scene arrays MB",
                       "photon map MB"],
                      [[r["scene"], r["integrator"], r["triangles"], r["peak_rss_mb"], r.get("rss_over_cornell"),
                        r["bvh_mb"], r["scene_arrays_mb"], r["photon_map_mb"]] for r in tp["memory"]]), ""]
        slope = next((r.get("bytes_per_triangle_slope") for r in tp["memory"] if "bytes_per_triangle_slope" in r),
                     None)
        if slope:
            out += [f"Peak RSS grows by {slope:.0f} bytes per triangle (10k to 1M triangles, pt).", ""]
    peer = results.get("peer")
    if peer:
        out += ["## 3. Against Mitsuba 3", ""]
        if "rows" in peer:
            out += [f"Mitsuba {peer['mitsuba']} (Dr.Jit {peer['drjit']}), variant **{peer['variant']}**"
                    f"{' (LLVM ' + str(peer['llvm']) + ')' if peer.get('llvm') else ''}, `path` integrator; Snell "
                    f"`pt`; Cornell box {peer['size']}x{peer['size']}, max_depth {peer['max_depth']}, 2 threads each, "
                    "one shared reference (Snell pt 1024 spp, max_depth 8). Budgets run alternately, best of 2; each "
                    "renderer's time is its process's CPU seconds around the render call alone, over 2 (harness/peer.py). "
                    f"Mitsuba's first render (JIT) took {peer['jit_first_render_seconds']:.2f} s and is not counted. "
                    f"Mitsuba vs reference region means: mean {100 * peer['agreement']['mean_rel_diff']:.2f}% apart.", "",
                    table(["renderer", "spp", "s", "Mpaths/s", "relMSE", "RMSE", "SMAPE", "FLIP", "efficiency"],
                          [[r["renderer"], r["spp"], r["seconds"], r["paths_per_second"] / 1e6, r["relmse"], r["rmse"],
                            r["smape"], r.get("flip"), r["efficiency"]] for r in peer["rows"]]), "",
                    "Time to Mitsuba's relMSE at each of its budgets (Snell's time read off its log-log error curve), "
                    "and camera paths/s at split=1 over Mitsuba's:", "",
                    table(["Mitsuba spp", "relMSE", "Mitsuba s", "Snell s", "Mitsuba / Snell time", "Snell split=1 s",
                           "Mitsuba / split=1 time", "split=1 paths/s over Mitsuba's (rr_depth 5)",
                           "same, Snell's rr_depth 8"],
                          [[b["spp"], b["target_relmse"], b["mitsuba_seconds"], b["snell_seconds"], b["time_ratio"],
                            b["snell_split1_seconds"], b["time_ratio_split1"], b["paths_ratio_split1"],
                            b.get("paths_ratio_split1_default_rr")] for b in peer.get("per_budget", [])]), "",
                    f"Time to Mitsuba's relMSE at its largest budget ({fmt(peer['target_relmse'])}): Mitsuba "
                    f"{fmt(peer['mitsuba_seconds'])} s, Snell {fmt(peer['snell_seconds'])} s (split=1: "
                    f"{fmt(peer['snell_split1_seconds'])} s): Snell is **{fmt(peer['time_ratio'])}x** faster "
                    f"(split=1: {fmt(peer['time_ratio_split1'])}x). A Snell camera path carries `split` first-bounce "
                    "continuations, so its paths/s is not Mitsuba's paths/s; the split=1 row is path for path.", ""]
        else:
            out += [f"Skipped: {peer.get('skipped')}", ""]
    svc = results.get("service")
    if svc and svc.get("rows"):
        out += ["## 4. Worker scaling and service overhead", "",
                f"Cornell {svc['size']}x{svc['size']}, pt {svc['spp']} spp, through redis + coordinator + workers on "
                "loopback (tests/cluster.py). End-to-end: POST to the SSE `end` event, client-side. Baseline: "
                "`snell render` of the same scene/spp/seed/tile size on as many threads, run just before: its render time "
                "(the workers are already running) and its process wall time (with start-up, scene load, EXR write).",
                "",
                table(["layout", "tile", "tiles", "tasks", "end-to-end s", "CLI render s", "service/CLI render",
                       "service/CLI process", "image tiles/s",
                       "tasks/s", "Msamples/s", "speed-up vs 1x1", "efficiency", "CLI speed-up vs 1 thread",
                       "first tile event s",
                       "first tile visible s", "coordinator CPU ms/task", "Redis CPU ms/task",
                       "cores to coordinator + Redis", "cores to workers"],
                      [[r["layout"], r["tile_size"], r["tiles"], r.get("tasks", r["tile_events"]), r["end_to_end_s"],
                        r["cli_seconds"], r["overhead_vs_cli"], r["overhead_vs_cli_process"], r["tiles_per_s"],
                        r["tasks_per_s"], r["msamples_per_s"],
                        r.get("speedup_over_1x1"), r.get("efficiency"), r.get("cli_speedup_over_1t"),
                        r["first_tile_event_s"],
                        r["first_tile_visible_s"], r.get("coordinator_cpu_ms_per_task"),
                        r.get("redis_cpu_ms_per_task"), r.get("queue_cores"), r.get("worker_cores")]
                       for r in svc["rows"]]),
                "'cores to ...': CPU seconds over the end-to-end time, on average over the job; the CLI has both "
                "cores to itself, the service's workers share them with the coordinator and Redis.", ""]
        if svc.get("pm"):
            out += ["Photon mapping, 256x256, 16 passes of 100000 photons, tile 64: 2 workers x 1 thread over 1 x 1. "
                    "Maps per pass: photon maps built (RenderStats.photon_maps_built, summed over workers) over the "
                    "passes (1 = each built once). Baseline: `snell render --integrator pm` of the same scene, "
                    "passes, seed and tile size on as many threads, just before the job; its 2 threads share each "
                    "pass's map (built on both), where the 2 workers each build the maps of their own passes.", "",
                    table(["scene", "layout", "end-to-end s", "passes/s", "speed-up vs 1x1", "CLI render s",
                           "service/CLI render", "CLI speed-up vs 1 thread", "maps per pass",
                           "tasks", "coordinator CPU ms/task", "Redis CPU ms/task", "worker CPU ms/task",
                           "cores to coordinator + Redis", "cores to workers"],
                          [[r["scene"], r["layout"], r["end_to_end_s"], r["passes_per_s"], r.get("speedup_over_1x1"),
                            r.get("cli_seconds"), r.get("overhead_vs_cli"), r.get("cli_speedup_over_1t"),
                            r["photon_maps_per_pass"], r["tasks"], r["coordinator_cpu_ms_per_task"],
                            r.get("redis_cpu_ms_per_task"),
                            1000 * r["worker_cpu_s"] / max(r["tasks"], 1) if r.get("worker_cpu_s") else None,
                            r.get("queue_cores"), r.get("worker_cores")]
                           for r in svc["pm"]]), ""]
    elif svc:
        out += ["## 4. Worker scaling", "", f"Skipped: {svc.get('skipped')}", ""]
    if results.get("queue"):
        from .queue_sim import report_section
        out += report_section(results["queue"])
    out += api_section(results.get("api"))
    view = results.get("viewer")
    if view and view.get("rows"):
        r = view["rows"][0]
        out += ["## 5. Viewer responsiveness", "",
                f"web/bench.html in Debian's Chromium: two {r['size']}x{r['size']} renders, {r['tile_updates_per_s']} "
                "tile updates per second (real 32x32 EXRs decoded in workers) and both histograms recomputed "
                "every 500 ms as the job view does, then an exposure drag (a preview of every second pixel per "
                "frame, the full images once it stops: draw.js lookChanged) and the same drag with previews off "
                "(a full re-tone-map of both images per frame); the page runs under the viewer's CSP. Baseline, "
                "same run: the same page with no updates. Frame intervals of a CPU-starved browser say more about "
                "the machine's load (in the header) than about the viewer.", "",
                table(["decoder", "tiles applied", "errors", "idle frame p95 ms", "live frame p95 ms", "live/idle",
                       "live draw ms/frame", "drag frame p95 ms", "drag/idle", "drag draw ms/frame",
                       "drag without previews: frame p95 ms", "draw ms/frame", "drag draw / without previews",
                       "decode ms/tile", "histograms ms"],
                      [[r["decoder"], r["tiles_applied"], r["errors"], r["idle_frame_ms_p95"], r["live_frame_ms_p95"],
                        r["live_frame_p95_vs_idle"], r["live_draw_ms_mean"], r["drag_frame_ms_p95"],
                        r["drag_frame_p95_vs_idle"], r["drag_draw_ms_mean"], r.get("drag_full_frame_ms_p95"),
                        r.get("drag_full_draw_ms_mean"), r.get("drag_draw_vs_full"), r["decode_ms_mean"],
                        r.get("histogram_ms_mean")]]), ""]
    return "\n".join(out) + "\n"


def console_table(results: dict) -> str:
    rows = targets(results)
    width = max((len(r[0]) for r in rows), default=10)
    lines = ["Snell benchmark: targets"]
    for t, m, ok in rows:
        lines.append(f"  {t:<{width}}  {ok:<6} {m}")
    for scene, t in (results.get("trade") or {}).items():
        eq = t["equal_time"]
        lines.append(f"  {scene:<20} T={eq['T']:.2f}s best pt {eq['best'].get('pt', {}).get('config')} "
                     f"best pm {eq['best'].get('pm', {}).get('config')} PT/PM relMSE {fmt(eq.get('pt_over_pm_relmse'))}")
    return "\n".join(lines)


def api_section(api: dict | None) -> list[str]:
    """Section 4b: the coordinator's HTTP side under big requests and load (harness/api_load.py)."""
    if not api:
        return []
    if api.get("skipped"):
        return ["## 4b. HTTP API under load", "", f"Skipped: {api['skipped']}", ""]
    ph, sub, rss = api["phases"], api["submits"], api["rss"]
    return ["## 4b. HTTP API under load", "",
            "A probe asks /healthz every 10 ms while the coordinator takes, in turn: a "
            f"{api['upload']['bytes'] / 2**20:.0f} MB OBJ uploaded with a job ({api['upload']['seconds']:.1f} s), a job "
            f"with a {api['inline']['bytes'] / 2**20:.0f} MB inline mesh ({api['inline']['seconds']:.1f} s), the EXR of "
            f"a {api['exr']['size']}^2 render read three times ({api['exr']['seconds']:.2f} s each), and "
            f"{sub['n']} concurrent submissions. Baseline: the probe on the idle coordinator, and one idle submission "
            f"({sub['idle_accept_ms']:.1f} ms).", "",
            table(["phase", "probes", "/healthz p50 ms", "p99 ms", "max ms", "p99 / idle p99"],
                  [[k, v["n"], v["healthz_p50_ms"], v["healthz_p99_ms"], v["healthz_max_ms"], v["p99_over_idle"]]
                   for k, v in ph.items()]), "",
            f"Submissions: {sub['accepted']} accepted, {sub['429']} x 429, {sub['5xx']} x 5xx; accept p50 "
            f"{sub['accept_p50_ms']:.0f} ms ({sub['p50_over_idle']:.1f}x idle), p99 {sub['accept_p99_ms']:.0f} ms "
            f"({sub['p99_over_idle']:.1f}x idle). Coordinator RSS {rss['before_mb']:.0f} MB before, "
            f"{rss['after_mb']:.0f} MB after ({rss['after_over_before']:.2f}x).", ""]
