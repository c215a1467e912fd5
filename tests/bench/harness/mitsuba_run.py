"""Run in a subprocess of its own (an LLVM failure aborts the process): render
a Snell scene file with Mitsuba 3's `path` integrator at several spp and write
the images and timings.

    python -m harness.mitsuba_run SCENE.json OUT_DIR --variant llvm_ad_rgb --spp 4,16,64 --max-depth 8

The conversion keeps what Snell renders: triangle meshes and quads as meshes
with face normals, diffuse reflectances as two-sided RGB diffuse BSDFs (Snell's
diffuse is two-sided), one-sided area emission with the same RGB radiance, the
pinhole camera with the same vertical field of view and look-at frame, a box
pixel filter (Snell adds each sample to its own pixel) and the same max_depth."""
import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


def write_ply(path: Path, positions: np.ndarray, indices: np.ndarray) -> None:
    faces = np.zeros(len(indices), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    faces["n"], faces["i"] = 3, indices
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(positions)}\n"
              "property float x\nproperty float y\nproperty float z\n"
              f"element face {len(indices)}\nproperty list uchar int vertex_indices\nend_header\n")
    with open(path, "wb") as f:
        f.write(header.encode())
        f.write(positions.astype("<f4").tobytes())
        f.write(faces.tobytes())


def scene_dict(mi, scene: dict, folder: Path, spp: int, max_depth: int, rr_depth: int) -> dict:
    cam = scene["camera"]
    out = {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": max_depth, "rr_depth": rr_depth},
        "sensor": {
            "type": "perspective", "fov": cam["fov_deg"], "fov_axis": "y",
            "to_world": mi.ScalarTransform4f().look_at(origin=cam["position"], target=cam["look_at"],
                                                       up=cam.get("up", [0, 1, 0])),
            "film": {"type": "hdrfilm", "width": cam["width"], "height": cam["height"], "rfilter": {"type": "box"},
                     "pixel_format": "rgb"},
            "sampler": {"type": "independent", "sample_count": spp},
        },
    }
    for i, shape in enumerate(scene["shapes"]):
        if "mesh" in shape:
            pos = np.array(shape["mesh"]["positions"], dtype=np.float32).reshape(-1, 3)
            idx = np.array(shape["mesh"]["indices"], dtype=np.int32).reshape(-1, 3)
        elif "quad" in shape:
            c, u, v = (np.array(shape["quad"][k], dtype=np.float32) for k in ("corner", "edge_u", "edge_v"))
            pos = np.stack([c, c + u, c + u + v, c + v])
            idx = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int32)
        else:
            raise ValueError(f"shape {i}: only meshes and quads are converted")
        ply = folder / f"shape{i}.ply"
        write_ply(ply, pos, idx)
        entry = {"type": "ply", "filename": str(ply), "face_normals": True}
        material = shape.get("material", {"diffuse": {}})
        if "diffuse" not in material:
            raise ValueError(f"shape {i}: only diffuse materials are converted")
        refl = material["diffuse"].get("reflectance", [0.8, 0.8, 0.8])
        entry["bsdf"] = {"type": "twosided", "bsdf": {"type": "diffuse",
                                                      "reflectance": {"type": "rgb", "value": refl}}}
        if "emission" in shape:
            entry["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": shape["emission"]["radiance"]}}
        out[f"shape{i}"] = entry
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("scene", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--variant", default="llvm_ad_rgb")
    ap.add_argument("--spp", default="4,16,64")
    ap.add_argument("--max-depth", type=int, default=8)
    ap.add_argument("--rr-depth", type=int, default=5, help="Mitsuba's default")
    ap.add_argument("--chunk", type=int, default=64, help="largest spp per mi.render call (memory)")
    a = ap.parse_args()
    import drjit as dr
    import mitsuba as mi
    mi.set_variant(a.variant)
    a.out.mkdir(parents=True, exist_ok=True)
    scene_json = json.loads(a.scene.read_text())
    result = {"mitsuba": mi.__version__, "drjit": dr.__version__, "variant": a.variant, "renders": []}

    def render(spp: int, seed: int) -> tuple[np.ndarray, float, float]:
        """The image, wall seconds and CPU seconds (every thread of this process)."""
        chunks = [a.chunk] * (spp // a.chunk) + ([spp % a.chunk] if spp % a.chunk else [])
        start, cpu = time.perf_counter(), time.process_time()
        acc = None
        for k, n in enumerate(chunks):
            img = np.array(mi.render(scene, spp=n, seed=seed * 1000 + k), dtype=np.float64)
            acc = img * n if acc is None else acc + img * n
        return acc / spp, time.perf_counter() - start, time.process_time() - cpu

    t0 = time.perf_counter()
    scene = mi.load_dict(scene_dict(mi, scene_json, a.out, 4, a.max_depth, a.rr_depth))
    result["load_seconds"] = time.perf_counter() - t0
    _, result["first_render_seconds"], _ = render(4, 999)  # JIT compile (llvm) and warm-up
    result["threads"] = dr.thread_count() if hasattr(dr, "thread_count") else None
    for i, spp in enumerate(int(s) for s in a.spp.split(",")):
        img, seconds, cpu = render(spp, i + 1)
        np.save(a.out / f"mitsuba-{spp}.npy", img.astype(np.float32))
        result["renders"].append({"spp": spp, "seconds": seconds, "cpu_seconds": cpu,
                                  "paths_per_second": img.shape[0] * img.shape[1] * spp / seconds})
        print(f"mitsuba {a.variant} {spp} spp: {seconds:.2f} s", file=sys.stderr, flush=True)
    (a.out / "mitsuba.json").write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
