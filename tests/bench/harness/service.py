"""Part 4: worker scaling and service overhead, through the real service:
redis-server, the coordinator and snell-worker processes on 127.0.0.1, started
and stopped by PID with tests/cluster.py.

For each worker layout (1 worker x 2 threads, 2 x 1, 1 x 1) one cluster is
started, its workers connect, and the same Cornell job is submitted once per
tile size (16, 32, 64). Times are client-side: from just before POST /api/v1/jobs
to the SSE `end` event (end-to-end), to the first SSE `tile` event, and to that
tile's EXR downloaded (first tile visible). The baseline is `snell render` of the
same scene, spp, seed, tile size and thread count, run right before each job: its render time
(stats `seconds`, as the workers' processes are already up and the job's
overhead is queueing, transport and merging), and its whole process wall time.
The coordinator's CPU seconds (/proc, every thread) from submission to the end
event, over the tasks committed, is its cost per task.

Photon mapping (photon_scaling): 2 workers x 1 thread over 1 x 1 on the Cornell
box and underwater, PM_PASSES passes; each pass builds one photon map, and the
render's photon_maps_per_pass (RenderPublic) says how often each was built."""
import json
import sys
import threading
import time
from pathlib import Path

import httpx

from .common import Env, REPO, cluster_module, render, scene_variant
from .queue_sim import process_cpu_s, redis_cpu_s

LAYOUTS = [("1x2", 1, 2), ("2x1", 2, 1), ("1x1", 1, 1)]


class EventWatcher(threading.Thread):
    """Reads a job's SSE stream; records when the first tile and the end arrive."""

    def __init__(self, url: str, headers: dict | None = None):
        super().__init__(daemon=True)
        self.url, self.first_tile, self.end, self.tiles, self.error = url, None, None, 0, None
        self.headers = headers
        self.first_index = None

    def run(self) -> None:
        try:
            with httpx.stream("GET", self.url, timeout=httpx.Timeout(600, connect=10), headers=self.headers) as resp:
                event = None
                for line in resp.iter_lines():
                    if line.startswith("event: "):
                        event = line[7:]
                    elif line.startswith("data: ") and event == "tile":
                        self.tiles += 1
                        if self.first_tile is None:
                            self.first_tile = time.perf_counter()
                            self.first_index = json.loads(line[6:])["index"]
                    elif line.startswith("data: ") and event == "end":
                        self.end = time.perf_counter()
                        return
        except Exception as e:  # reported by the caller
            self.error = e


def run_job(url: str, job: dict, headers: dict | None = None, coordinator_pids: list[int] = (),
            redis=None, worker_pids: list[int] = ()) -> dict:
    """One job through the service, timed client-side; with the CPU seconds of the
    coordinators, Redis (a client of it, if given) and the workers from submission to
    the end event."""
    cpu0 = sum(process_cpu_s(p) for p in coordinator_pids)
    redis0 = redis_cpu_s(redis) if redis is not None else None
    workers0 = sum(process_cpu_s(p) for p in worker_pids)
    t0 = time.perf_counter()
    r = httpx.post(f"{url}/api/v1/jobs", json=job, timeout=30, headers=headers)
    r.raise_for_status()
    job_id = r.json()["id"]
    watcher = EventWatcher(f"{url}/api/v1/jobs/{job_id}/events", headers)
    watcher.start()
    while watcher.first_tile is None and watcher.is_alive():
        time.sleep(0.002)
    visible = None
    if watcher.first_tile is not None:
        render = job["renders"][0]["name"]
        httpx.get(f"{url}/api/v1/jobs/{job_id}/renders/{render}/tiles/{watcher.first_index}.exr",
                  timeout=30, headers=headers).raise_for_status()
        visible = time.perf_counter() - t0
    watcher.join(900)
    cpu = sum(process_cpu_s(p) for p in coordinator_pids) - cpu0
    redis_cpu = redis_cpu_s(redis) - redis0 if redis is not None else None
    worker_cpu = sum(process_cpu_s(p) for p in worker_pids) - workers0
    if watcher.error or watcher.end is None:
        raise RuntimeError(f"job {job_id} did not end: {watcher.error}")
    status = httpx.get(f"{url}/api/v1/jobs/{job_id}", timeout=10, headers=headers).json()
    t_exr = time.perf_counter()
    httpx.get(f"{url}/api/v1/jobs/{job_id}/renders/{job['renders'][0]['name']}.exr", timeout=60,
              headers=headers).raise_for_status()
    render = status["renders"][0]
    return {"job": job_id, "status": status["status"], "end_to_end_s": watcher.end - t0,
            "first_tile_event_s": watcher.first_tile - t0, "first_tile_visible_s": visible,
            "exr_download_s": time.perf_counter() - t_exr, "tile_events": watcher.tiles,
            "samples": render["samples"], "coordinator_cpu_s": cpu, "redis_cpu_s": redis_cpu,
            "worker_cpu_s": worker_cpu,
            "photon_maps_per_pass": render.get("photon_maps_per_pass")}


def measured_job(c, job: dict) -> dict:
    """run_job, with the tasks it took (the coordinators' counter) and the CPU per task."""
    before = c.metrics().get("snell_tasks_done_total", 0)
    res = run_job(c.url, job, c.headers(), [x.proc.pid for x in c.coordinators], c.redis.client(),
                  [w.proc.pid for w in c.workers])
    tasks = c.metrics().get("snell_tasks_done_total", 0) - before
    queue_cpu = res["coordinator_cpu_s"] + res["redis_cpu_s"]
    return {**res, "tasks": int(tasks), "coordinator_cpu_ms_per_task": 1000 * res["coordinator_cpu_s"] / max(tasks, 1),
            "redis_cpu_ms_per_task": 1000 * res["redis_cpu_s"] / max(tasks, 1),
            # The machine's cores the coordinator and Redis took over the job, on average: on
            # one shared machine the workers render on what is left.
            "queue_cores": queue_cpu / res["end_to_end_s"],
            "worker_cores": res["worker_cpu_s"] / res["end_to_end_s"]}


def connected(cluster, c, workers: int) -> None:
    """The workers connected, and every coordinator's parsing processes started: their
    start-up (about a CPU second each, once per coordinator) would otherwise take the
    shared cores from the first measured job's workers (pm Cornell, 2 workers over 1,
    measured 1.47x with it overlapping, when the run's later jobs did not)."""
    cluster.wait_until(lambda: len(httpx.get(f"{c.url}/api/v1/workers", timeout=5,
                                             headers=c.headers("admin")).json()["workers"]) >= workers,
                       30, "workers to connect")
    c.wait_parsers_ready()


def scaling(env: Env) -> dict:
    cluster = cluster_module()
    if not cluster.WORKER_BIN.exists():
        return {"skipped": f"{cluster.WORKER_BIN} is not built"}
    size, spp = (32, 8) if env.smoke else (256, 64)
    tile_sizes = [16] if env.smoke else [16, 32, 64]
    work = env.work / "service"
    work.mkdir(parents=True, exist_ok=True)
    scene_path = scene_variant("cornell", work, size, size)
    scene = json.loads(scene_path.read_text())
    logs = work / "logs"
    logs.mkdir(exist_ok=True)
    rows = []
    for layout, workers, threads in LAYOUTS:
        # The coordinator's own defaults for leases and heartbeats, not the tests' fast ones.
        with cluster.Cluster(logs, workers=workers, threads=threads, log_level="warning", lease_timeout_s=10.0,
                             heartbeat_ms=2000) as c:
            connected(cluster, c, workers)
            for tile in tile_sizes:
                cli_threads = workers * threads
                cli = render(env, scene_path, "pt", spp, work / f"cli-{layout}-{tile}.exr", threads=cli_threads,
                             seed=3, tile_size=tile)
                job = {"scene": scene, "renders": [{"name": "pt", "integrator": "pt", "spp": spp}],
                       "tile_size": tile, "seed": 3}
                res = measured_job(c, job)
                tiles = ((size + tile - 1) // tile) ** 2
                row = {"layout": layout, "workers": workers, "threads": threads, "tile_size": tile,
                       "tiles": tiles, "spp": spp, "cli_seconds": cli["seconds"],
                       "cli_wall_seconds": cli["wall_seconds"], **res,
                       "tasks_per_s": res["tasks"] / res["end_to_end_s"],
                       "tiles_per_s": tiles / res["end_to_end_s"],
                       "msamples_per_s": size * size * spp / res["end_to_end_s"] / 1e6,
                       "overhead_vs_cli": res["end_to_end_s"] / cli["seconds"],
                       "overhead_vs_cli_process": res["end_to_end_s"] / cli["wall_seconds"]}
                rows.append(row)
                env.say(f"  {layout} tile {tile}: {res['end_to_end_s']:.2f} s end to end vs CLI {cli['seconds']:.2f} s "
                        f"(x{row['overhead_vs_cli']:.3f}), first tile visible {res['first_tile_visible_s']:.3f} s, "
                        f"coordinator {row['coordinator_cpu_ms_per_task']:.3f} ms CPU/task")
    for tile in tile_sizes:
        by = {r["layout"]: r for r in rows if r["tile_size"] == tile}
        one = by["1x1"]["msamples_per_s"]
        cli_one = by["1x1"]["cli_seconds"]
        for r in by.values():
            r["speedup_over_1x1"] = r["msamples_per_s"] / one
            r["efficiency"] = r["speedup_over_1x1"] / (r["workers"] * r["threads"])
            # The CLI's own 2-thread over 1-thread speed-up in the same run: what 2 cores gave
            # here at the time, for judging the service's.
            r["cli_speedup_over_1t"] = cli_one / r["cli_seconds"]
    return {"size": size, "spp": spp, "rows": rows, "pm": photon_scaling(env, cluster, work, logs)}


PM_SCENES = ("cornell", "underwater")
PM_PASSES, PM_TILE, PM_REPEATS = 16, 64, 3


def photon_scaling(env: Env, cluster, work: Path, logs: Path) -> list[dict]:
    """pm, 2 workers x 1 thread over 1 x 1: each pass is one photon map, and pass
    affinity should build each about once (photon_maps_per_pass from RenderPublic)."""
    size, passes = (32, 3) if env.smoke else (256, PM_PASSES)
    rows = []
    for layout, workers in (("2x1", 2), ("1x1", 1)):
        with cluster.Cluster(logs, workers=workers, threads=1, log_level="warning", lease_timeout_s=10.0,
                             heartbeat_ms=2000) as c:
            connected(cluster, c, workers)
            for name in PM_SCENES:
                path = scene_variant(name, work, size, size)
                scene = json.loads(path.read_text())
                files = {m: (path.parent / m).read_bytes()
                         for m in (s.get("mesh", {}).get("file") for s in scene.get("shapes", [])) if m}
                if files:  # meshes go up first, the scene refers to them by blob
                    for shape in scene["shapes"]:
                        if shape.get("mesh", {}).get("file"):
                            content = files[shape["mesh"].pop("file")]
                            shape["mesh"]["blob"] = httpx.post(f"{c.url}/api/v1/blobs", content=content, timeout=30,
                                                               headers=c.headers()).json()["sha256"]
                # The baseline: the CLI on as many threads, just before each job (its 2 threads
                # share one map a pass and build it together; the workers each build their own).
                # A pm job here takes 3-9 s, and one run of it moved by 30% between runs on this
                # VM (the CLI's own 2-over-1 went from 1.27 to 1.79), so each is the median of
                # PM_REPEATS pairs.
                runs = []
                for k in range(1 if env.smoke else PM_REPEATS):
                    cli = render(env, path, "pm", passes, work / f"cli-pm-{name}-{layout}.exr", threads=workers,
                                 seed=5, tile_size=PM_TILE)
                    job = {"scene": scene, "renders": [{"name": "pm", "integrator": "pm", "passes": passes}],
                           "tile_size": PM_TILE, "seed": 5 + k}
                    runs.append((measured_job(c, job), cli["seconds"]))
                res, _ = sorted(runs, key=lambda x: x[0]["end_to_end_s"])[len(runs) // 2]
                cli_seconds = sorted(x[1] for x in runs)[len(runs) // 2]
                rows.append({"layout": layout, "workers": workers, "scene": name, "passes": passes, **res,
                             "passes_per_s": passes / res["end_to_end_s"], "cli_seconds": cli_seconds,
                             "overhead_vs_cli": res["end_to_end_s"] / cli_seconds,
                             "end_to_end_runs_s": [x[0]["end_to_end_s"] for x in runs],
                             "cli_runs_s": [x[1] for x in runs]})
                each = ", ".join(f"{x[0]['end_to_end_s']:.2f}" for x in runs)
                env.say(f"  pm {name} {layout}: {res['end_to_end_s']:.2f} s (runs {each}; CLI {cli_seconds:.2f} s), "
                        f"{res['photon_maps_per_pass']} maps/pass, "
                        f"coordinator {rows[-1]['coordinator_cpu_ms_per_task']:.3f} ms CPU/task")
    for name in PM_SCENES:
        by = {r["layout"]: r for r in rows if r["scene"] == name}
        for r in by.values():
            r["speedup_over_1x1"] = r["passes_per_s"] / by["1x1"]["passes_per_s"]
            r["cli_speedup_over_1t"] = by["1x1"]["cli_seconds"] / r["cli_seconds"]
    return rows


def pm_only(argv: list[str] | None = None) -> int:
    """`python -m harness.service [--build DIR] [--out DIR] [--smoke]` (from tests/bench):
    photon_scaling alone, a few minutes where the whole service part takes about 13. Its
    rows, with the machine and its load average before and after, go to
    <out>/service_pm.json, beside the parts bench.py saves rather than into them:
    summary.md reports the service part as one run (bench.py --parts service)."""
    import argparse
    import os

    from .common import machine
    ap = argparse.ArgumentParser(description=pm_only.__doc__)
    ap.add_argument("--build", type=Path, default=REPO / "build")
    ap.add_argument("--out", type=Path, default=REPO / "tests" / "bench" / "results")
    ap.add_argument("--smoke", action="store_true")
    a = ap.parse_args(argv)
    env = Env(build=a.build.resolve(), out=a.out.resolve(), work=(a.out / "cache" / "work").resolve(), smoke=a.smoke)
    work = env.work / "service"
    logs = work / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    before = {**machine(), "date": time.strftime("%Y-%m-%d %H:%M %Z")}
    start = time.perf_counter()
    rows = photon_scaling(env, cluster_module(), work, logs)
    out = {"machine": before, "seconds": time.perf_counter() - start, "load_avg_after": list(os.getloadavg()),
           "rows": rows}
    (env.out / "service_pm.json").write_text(json.dumps(out, indent=1, default=str))
    for r in rows:
        print(f"{r['scene']} {r['layout']}: {r['end_to_end_s']:.2f} s, maps/pass {r['photon_maps_per_pass']}, "
              f"x{r['speedup_over_1x1']:.3f} over 1x1")
    return 0


if __name__ == "__main__":
    sys.exit(pm_only())
