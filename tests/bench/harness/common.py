"""Shared pieces of the benchmark: paths, running the CLI with its peak memory,
reading EXRs, scene variants and hashes, and the machine description."""
import hashlib
import json
import sys
import os
import platform
import shutil
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[3]
SCENES = REPO / "renderer" / "scenes"
EXAMPLES = ("cornell", "underwater", "underwater_reverse", "glass")


@dataclass
class Env:
    """Where the binaries are and where results go, for one run of the harness."""
    build: Path
    out: Path                # results folder (CSV, PNG, markdown)
    work: Path               # scratch (EXRs of the sweeps), under out/cache
    smoke: bool = False      # tiny images and budgets: the `make test` smoke run
    log: list = field(default_factory=list)

    @property
    def cli(self) -> Path:
        return self.build / "renderer" / "snell"

    @property
    def bench_tool(self) -> Path:
        return self.build / "tests" / "bench" / "snell-bench"

    @property
    def peak_rss_tool(self) -> Path:
        return self.build / "tests" / "bench" / "snell-peak-rss"

    @property
    def cache(self) -> Path:
        return self.out / "cache"

    def say(self, text: str) -> None:
        print(text, flush=True)
        self.log.append(text)


def cluster_module():
    """tests/cluster.py (real processes on loopback, stopped by PID), imported from the tests folder."""
    sys.path.insert(0, str(REPO / "tests"))
    import cluster
    return cluster


def run_with_rss(argv: list[str], timeout: float = 3600) -> tuple[float, int, bytes, bytes]:
    """Run a command and wait for it with wait4: (wall seconds, peak RSS bytes, stdout, stderr)."""
    wall, rss, _, out, err = run_with_usage(argv, timeout)
    return wall, rss, out, err


def run_with_usage(argv: list[str], timeout: float = 3600,
                   peak_rss_tool: Path | None = None) -> tuple[float, int, float, bytes, bytes]:
    """Run a command and wait for it with wait4: (wall s, peak RSS bytes, CPU s (user + sys), stdout, stderr).

    A child's ru_maxrss counts what it held before exec, i.e. this Python process
    forked; with peak_rss_tool (snell-peak-rss) the command is forked from that
    small program instead, which reports the command's own peak. Without it the
    RSS is an upper bound (0 is returned when it cannot be told apart)."""
    import tempfile
    rss_file = None
    if peak_rss_tool and peak_rss_tool.exists():
        fd, rss_file = tempfile.mkstemp(suffix=".rss")
        os.close(fd)
        argv = [str(peak_rss_tool), rss_file, *map(str, argv)]
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        start = time.perf_counter()
        p = subprocess.Popen(argv, stdout=out, stderr=err)
        deadline = start + timeout
        while True:
            pid, status, usage = os.wait4(p.pid, os.WNOHANG)
            if pid:
                break
            if time.perf_counter() > deadline:
                p.kill()
                os.wait4(p.pid, 0)
                raise TimeoutError(f"{argv[0]} ran over {timeout} s")
            time.sleep(0.005)
        wall = time.perf_counter() - start
        p.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read(), err.read()
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, argv))} failed ({p.returncode}):\n{stderr.decode(errors='replace')}")
    rss = usage.ru_maxrss * 1024
    if rss_file:
        text = Path(rss_file).read_text().strip()
        os.unlink(rss_file)
        rss = int(text) if text else 0
    return wall, rss, usage.ru_utime + usage.ru_stime, stdout, stderr


def param_args(params: dict | None) -> list[str]:
    args = []
    for name, value in (params or {}).items():
        args += ["--param", f"{name}={json.dumps(value) if isinstance(value, bool) else value}"]
    return args


def render(env: Env, scene: Path, integrator: str, units: int, out: Path, threads: int = 2, seed: int = 0,
           params: dict | None = None, tile_size: int = 32) -> dict:
    """`snell render` with --stats; returns the stats record plus wall time and peak RSS."""
    stats_path = out.with_suffix(".stats.json")
    budget = "--spp" if integrator == "pt" else "--passes"
    argv = [str(env.cli), "render", str(scene), "--integrator", integrator, budget, str(units), "--threads",
            str(threads), "--seed", str(seed), "--tile-size", str(tile_size), "-q", "-o", str(out),
            "--stats", str(stats_path), *param_args(params)]
    if threads == 1 and shutil.which("taskset"):
        # `snell render --threads 1` still runs its tiles on every core (render_image's
        # tile loop uses the caller's TBB arena); pinned to one CPU, TBB uses one thread.
        argv = ["taskset", "-c", str(min(os.sched_getaffinity(0))), *argv]
    wall, rss, cpu, _, _ = run_with_usage(argv, peak_rss_tool=env.peak_rss_tool)
    stats = json.loads(stats_path.read_text())
    for k in ("camera_paths", "rays", "nonfinite_samples", "samples", "photons_emitted", "photons_stored",
              "photon_map_bytes", "photon_maps_built"):
        stats[k] = int(stats.get(k, 0))
    stats["wall_seconds"], stats["peak_rss_bytes"], stats["cpu_seconds"] = wall, rss, cpu
    return stats


def render_timed(env: Env, scene: Path, spp: int, out: Path, threads: int = 2, seed: int = 0,
                 params: dict | None = None, tile_size: int = 32) -> dict:
    """`snell-bench render`: the path tracer as `snell render` runs it, timed around the
    render call alone (cpu_seconds, seconds), the way the peer part times Mitsuba. A
    CLI process's CPU less a start-up measured at 1x1 pixel still counts the EXR
    write of the whole image (zip, in OpenEXR's threads) as rendering."""
    argv = [str(env.bench_tool), "render", str(scene), "--out", str(out), "--spp", str(spp), "--threads", str(threads),
            "--seed", str(seed), "--tile-size", str(tile_size), *param_args(params)]
    return json.loads(subprocess.run(argv, check=True, capture_output=True, text=True, timeout=3600).stdout)


def startup_cpu(env: Env, scene: Path, repeats: int = 3) -> float:
    """CPU seconds of `snell render --integrator pt` of the scene at 1x1 pixel and 1 spp:
    process start, scene load and BVH build, and the write of a 1x1 EXR. Subtracted from
    a render's CPU time to get the CPU time of the render itself (photon maps included),
    but for the write of the full image, which it leaves in (render_timed does not)."""
    tiny = json.loads(scene.read_text())
    tiny.setdefault("camera", {}).update(width=1, height=1)
    path = scene.with_name(scene.stem + "-1x1.json")
    path.write_text(json.dumps(tiny))
    cpus = [render(env, path, "pt", 1, path.with_suffix(".exr"), threads=1)["cpu_seconds"] for _ in range(repeats)]
    return min(cpus)


def read_exr(path: Path) -> dict:
    """rgb (h, w, 3) mean, variance (h, w, 3) of the mean, samples (h, w), in float64 for the error metrics.
    The reading itself is tests/cluster.py's, which the service tests use too."""
    if str(REPO / "tests") not in sys.path:
        sys.path.insert(0, str(REPO / "tests"))
    import cluster
    image = cluster.read_exr(path)
    return {"rgb": image["rgb"].astype(np.float64), "variance": image["variance"].astype(np.float64),
            "samples": image["samples"], "meta": image["meta"]}


def write_exr(path: Path, rgb: np.ndarray) -> None:
    import OpenImageIO as oiio
    h, w, _ = rgb.shape
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(w, h, 3, oiio.FLOAT))
    out.write_image(np.ascontiguousarray(rgb, dtype=np.float32))
    out.close()


def scene_variant(name: str, work: Path, width: int | None = None, height: int | None = None,
                  camera: dict | None = None) -> Path:
    """An example scene, optionally at another resolution, written beside copies of its meshes."""
    src = SCENES / f"{name}.json"
    scene = json.loads(src.read_text())
    cam = scene.setdefault("camera", {})
    if width:
        cam.update(width=width, height=height)
    cam.update(camera or {})
    for shape in scene.get("shapes", []):
        mesh_file = shape.get("mesh", {}).get("file")
        if mesh_file:
            target = work / mesh_file
            target.parent.mkdir(parents=True, exist_ok=True)
            if not target.exists():
                target.write_bytes((src.parent / mesh_file).read_bytes())
    tag = f"-{width}x{height}" if width else ""
    out = work / f"{name}{tag}.json"
    work.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(scene, indent=1))
    return out


def scene_hash(path: Path, extra: str = "") -> str:
    """sha256 of the scene's canonical JSON, its mesh files' bytes and `extra` (the recipe)."""
    scene = json.loads(path.read_text())
    h = hashlib.sha256(json.dumps(scene, sort_keys=True, separators=(",", ":")).encode())
    for shape in scene.get("shapes", []):
        mesh_file = shape.get("mesh", {}).get("file")
        if mesh_file:
            h.update((path.parent / mesh_file).read_bytes())
    h.update(extra.encode())
    return h.hexdigest()[:16]


def scene_size(path: Path) -> tuple[int, int]:
    cam = json.loads(path.read_text()).get("camera", {})
    return int(cam.get("width", 512)), int(cam.get("height", 512))


def bench_info(env: Env, scene: Path) -> dict:
    out = subprocess.run([str(env.bench_tool), "info", str(scene)], check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def machine() -> dict:
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        commit = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True).stdout.strip()
    except OSError:
        commit = "?"
    mem = 0
    try:
        mem = int(Path("/proc/meminfo").read_text().split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "memory_gb": round(mem / 2**30, 1), "os": platform.platform(),
            "python": platform.python_version(), "commit": commit, "load_avg": os.getloadavg()}
