"""Part 2: throughput against the raw Embree ceiling, the photon mapper's rates,
and peak memory against triangle count.

- snell-bench throughput renders with the path tracer and, alternating with it in
  the same process, replays the rays it traced (recorded through its own loop)
  through Bvh::intersect / Bvh::occluded (thin wrappers of rtcIntersect1 /
  rtcOccluded1: the single-ray ceiling) and through Bvh::intersect_stream /
  occluded_stream in the renderer's own streams (the packet ceiling), on the
  same threads, and runs the one-path-at-a-time reference loop on the same
  samples; the figures are ratios of the rates. Rates are per CPU second of the
  process over its threads (the rate on dedicated cores: the machine is shared).
- PM: photons traced per second of photon-map build (wall), camera-path lookups
  per second of gather (per thread: gather_seconds sums the tiles' times), and
  the photon map's bytes.
- Peak RSS (wait4's ru_maxrss) of `snell render` per scene and integrator, and for
  procedural meshes of 10k, 100k and 1M triangles (written at bench time under
  results/cache/, never committed)."""
import json
import subprocess
from pathlib import Path

import numpy as np

from .common import Env, render, startup_cpu

MESH_SIZES = {"10k": (100, 50), "100k": (316, 158), "1M": (1000, 500)}  # torus grid: 2 n m triangles


def write_torus_ply(path: Path, n: int, m: int) -> int:
    """A bumpy torus of 2 n m triangles as binary PLY; returns the triangle count."""
    u = np.linspace(0, 2 * np.pi, n, endpoint=False)
    v = np.linspace(0, 2 * np.pi, m, endpoint=False)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    r = 0.35 + 0.02 * np.sin(17 * uu) * np.cos(11 * vv)
    big = 1.0
    x = (big + r * np.cos(vv)) * np.cos(uu)
    z = (big + r * np.cos(vv)) * np.sin(uu)
    y = 0.6 + r * np.sin(vv)
    verts = np.stack([x, y, z], axis=-1).reshape(-1, 3).astype("<f4")
    i = np.arange(n)[:, None]
    j = np.arange(m)[None, :]
    a = i * m + j
    b = ((i + 1) % n) * m + j
    c = ((i + 1) % n) * m + (j + 1) % m
    d = i * m + (j + 1) % m
    tris = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    faces = np.zeros(len(tris), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    faces["n"] = 3
    faces["i"] = tris
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(verts)}\n"
              "property float x\nproperty float y\nproperty float z\n"
              f"element face {len(tris)}\nproperty list uchar int vertex_indices\nend_header\n")
    with open(path, "wb") as f:
        f.write(header.encode())
        f.write(verts.tobytes())
        f.write(faces.tobytes())
    return len(tris)


def mesh_scene(env: Env, label: str, width: int = 256, height: int = 192) -> Path:
    folder = env.cache / "meshes"
    folder.mkdir(parents=True, exist_ok=True)
    ply = folder / f"torus-{label}.ply"
    if not ply.exists():
        write_torus_ply(ply, *MESH_SIZES[label])
    scene = {
        "camera": {"position": [0, 2.4, 3.6], "look_at": [0, 0.4, 0], "fov_deg": 45, "width": width,
                   "height": height},
        "shapes": [
            {"name": "floor", "quad": {"corner": [-4, 0, 4], "edge_u": [8, 0, 0], "edge_v": [0, 0, -8]},
             "material": {"diffuse": {"reflectance": [0.7, 0.7, 0.7]}}},
            {"name": "torus", "mesh": {"file": ply.name}, "material": {"diffuse": {"reflectance": [0.6, 0.4, 0.3]}}},
            {"name": "light", "quad": {"corner": [-0.75, 3, -0.75], "edge_u": [1.5, 0, 0], "edge_v": [0, 0, 1.5]},
             "emission": {"radiance": [8, 8, 8]}},
        ],
    }
    path = folder / f"torus-{label}.json"
    path.write_text(json.dumps(scene, indent=1))
    return path


def renderer_vs_ceiling(env: Env, scenes: dict[str, Path]) -> list[dict]:
    rows = []
    spp, repeats = (1, 1) if env.smoke else (4, 3)
    for name, path in scenes.items():
        for threads in (1, 2):
            out = subprocess.run([str(env.bench_tool), "throughput", str(path), "--threads", str(threads), "--spp",
                                  str(spp if "torus" not in name else max(1, spp // 2)), "--repeats", str(repeats)],
                                 check=True, capture_output=True, text=True, timeout=1800)
            d = json.loads(out.stdout)
            rows.append({
                "scene": name, "threads": threads,
                "renderer_mrays_s": d["renderer"]["rays_per_cpu_second"] / 1e6,
                "renderer_mpaths_s": d["renderer"]["paths_per_cpu_second"] / 1e6,
                "ceiling_mrays_s": d["ceiling"]["rays_per_cpu_second"] / 1e6,
                "ceiling_intersect_mrays_s": d["ceiling"]["intersect_rays_per_cpu_second"] / 1e6,
                "ceiling_occluded_mrays_s": d["ceiling"]["occluded_rays_per_cpu_second"] / 1e6,
                "packet_ceiling_mrays_s": d["packet_ceiling"]["rays_per_cpu_second"] / 1e6,
                "packet_intersect_mrays_s": d["packet_ceiling"]["intersect_rays_per_cpu_second"] / 1e6,
                "packet_occluded_mrays_s": d["packet_ceiling"]["occluded_rays_per_cpu_second"] / 1e6,
                "fraction": d["fraction_of_ceiling"],
                "fraction_packet": d["fraction_of_packet_ceiling"],
                "reference_loop_mrays_s": d["reference_loop"]["rays_per_cpu_second"] / 1e6,
                "speedup_over_reference_loop": d["speedup_over_reference_loop"],
                "rays_per_path_renderer": d["renderer"]["rays_per_path"],
                "rays_per_path_recorded": d["recorded"]["rays_per_path"],
                "shadow_share": d["recorded"]["occluded"] / (d["recorded"]["intersect"] + d["recorded"]["occluded"]),
                "bvh_mismatches": d["recorded"]["bvh_check"]["mismatches"],
                "path_state_kb": d["renderer"]["path_state_bytes"] / 1024,
                "packet_width": d["renderer"]["packet_width"],
            })
            r = rows[-1]
            env.say(f"  {name} {threads}T: renderer {r['renderer_mrays_s']:.2f} Mrays/s, single-ray ceiling "
                    f"{r['ceiling_mrays_s']:.2f} -> {r['fraction']:.2f}x, packet ceiling {r['packet_ceiling_mrays_s']:.2f}"
                    f" -> {r['fraction_packet']:.2f}x, {r['renderer_mpaths_s']:.3f} Mpaths/s, "
                    f"{r['speedup_over_reference_loop']:.2f}x the one-path loop")
    for t1 in [r for r in rows if r["threads"] == 1]:
        t2 = next(r for r in rows if r["scene"] == t1["scene"] and r["threads"] == 2)
        t1["scaling_2_over_1"] = t2["scaling_2_over_1"] = t2["renderer_mrays_s"] / t1["renderer_mrays_s"]
    return rows


def photon_rates(env: Env, scenes: dict[str, Path]) -> list[dict]:
    """Rates per second of wall time (as the stats record times the phases) and,
    because the machine is shared and wall time then measures the neighbours,
    per CPU second: the render's CPU time (the process's, less its start-up)
    split between map build and gather in the proportion of their wall times."""
    rows = []
    passes = 1 if env.smoke else 4
    threads = 2
    params = {"photons_per_pass": 5000} if env.smoke else {}
    for name, path in scenes.items():
        s = render(env, path, "pm", passes, env.work / f"pmrate-{name}.exr", threads=threads, params=params)
        cpu = max(s["cpu_seconds"] - startup_cpu(env, path), 1e-6)
        build_cpu = cpu * s["photon_build_seconds"] / s["seconds"]
        gather_cpu = max(cpu - build_cpu, 1e-6)
        rows.append({
            "scene": name, "passes": passes, "photons_emitted": s["photons_emitted"],
            "photons_stored": s["photons_stored"],
            "traced_mphotons_s": s["photons_emitted"] / s["photon_build_seconds"] / 1e6,
            "stored_mphotons_s": s["photons_stored"] / s["photon_build_seconds"] / 1e6,
            "gather_mlookups_s_per_thread": s["camera_paths"] / s["gather_seconds"] / 1e6,
            "traced_mphotons_cpu_s": s["photons_emitted"] / build_cpu / 1e6,
            "gather_mlookups_cpu_s": s["camera_paths"] / gather_cpu / 1e6,
            "photon_map_mb": s["photon_map_bytes"] / 1e6,
            "bytes_per_photon": s["photon_map_bytes"] / max(1, s["photons_stored"] / passes),
            "build_share": s["photon_build_seconds"] / s["seconds"],
            "seconds_per_pass": s["seconds"] / passes,
        })
        r = rows[-1]
        env.say(f"  {name} pm: {r['traced_mphotons_s']:.2f} Mphotons/s traced, {r['gather_mlookups_s_per_thread']:.2f} "
                f"M lookups/s/thread, map {r['photon_map_mb']:.1f} MB")
    return rows


def memory(env: Env, scenes: dict[str, Path]) -> list[dict]:
    rows = []
    for name, path in scenes.items():
        for integrator in ("pt", "pm"):
            params = {"photons_per_pass": 5000} if env.smoke and integrator == "pm" else {}
            s = render(env, path, integrator, 1 if env.smoke else 2, env.work / f"rss-{name}-{integrator}.exr",
                       threads=2, params=params)
            b = s.get("build", {})
            rows.append({"scene": name, "integrator": integrator, "triangles": int(b.get("triangles", 0)),
                         "peak_rss_mb": s["peak_rss_bytes"] / 1e6, "bvh_mb": int(b.get("bvh_bytes", 0)) / 1e6,
                         "scene_arrays_mb": int(b.get("scene_bytes", 0)) / 1e6,
                         "photon_map_mb": s["photon_map_bytes"] / 1e6})
            r = rows[-1]
            env.say(f"  {name} {integrator}: peak RSS {r['peak_rss_mb']:.0f} MB ({r['triangles']} triangles, "
                    f"BVH {r['bvh_mb']:.1f} MB)")
    base = {r["integrator"]: r["peak_rss_mb"] for r in rows if r["scene"] == "cornell"}
    for r in rows:
        r["rss_over_cornell"] = r["peak_rss_mb"] / base[r["integrator"]] if r["integrator"] in base else None
    # Growth with triangle count: the slope between the smallest and largest mesh.
    meshes = sorted((r for r in rows if r["scene"].startswith("torus") and r["integrator"] == "pt"),
                    key=lambda r: r["triangles"])
    if len(meshes) >= 2:
        lo, hi = meshes[0], meshes[-1]
        slope = (hi["peak_rss_mb"] - lo["peak_rss_mb"]) * 1e6 / max(1, hi["triangles"] - lo["triangles"])
        for r in rows:
            r["bytes_per_triangle_slope"] = slope
    return rows
