"""Part `queue`: how far the queue scales, by simulation.

N simulated workers (asyncio gRPC clients in two processes, each process on
its own coordinator when there are two) lease, heartbeat and report real-sized
synthetic results (the sums of every pixel of the tile, as bytes) with no
rendering, against one and then two coordinators on one redis-server, all on
127.0.0.1. Each run saturates the queue: the clients call as fast as the
coordinators answer. Measured per run, over a fixed window after a warm-up:
tasks committed per second, Lease latency p50/p99 (client side), and the CPU
seconds per task of the coordinators (/proc/<pid>/stat, every thread) and of
Redis (INFO cpu), which are what the capacity estimates divide by.

Run alone: python -m harness.bench --parts queue. The same module is the
simulator's process (python -m harness.queue_sim --address ...)."""
import argparse
import asyncio
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from . import transport_floor
from .common import Env, REPO, cluster_module, render, scene_variant

SIZES = (8, 32, 128)
TILES = (16, 32, 64)
IMAGE = 2048
BATCH = 16        # tasks a simulated worker leases at once (the real worker's default, service/worker/worker.h)
# One ReportMany's bounds, the real worker's (service/worker/reporter.cpp kMaxBatch, kMaxBatchBytes):
# at tile 64 (278 KB a result) three results share a call.
REPORT_RESULTS, REPORT_BYTES = 16, 1 << 20
HEARTBEAT_MS = 2000
WARMUP_S, WINDOW_S = 1.0, 5.0
SMOKE = {"sizes": (8,), "tiles": (32,), "image": 256, "warmup": 0.5, "window": 1.5}
CLK_TCK = os.sysconf("SC_CLK_TCK")


def process_cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime, stime of every thread


def redis_cpu_s(r) -> float:
    info = r.info("cpu")
    return float(info["used_cpu_user"]) + float(info["used_cpu_sys"])


def percentile(values: list[float], q: float) -> float | None:
    if not values:
        return None
    values = sorted(values)
    return values[min(len(values) - 1, int(q * len(values)))]


def machine_busy_s() -> tuple[float, float]:
    """(busy, total) CPU seconds of the whole machine, every core, from /proc/stat: how
    much of the cores a run used, whoever used them (simulators, coordinators, Redis)."""
    fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    idle = fields[3] + fields[4]  # idle, iowait
    return (sum(fields) - idle) / CLK_TCK, sum(fields) / CLK_TCK


def snapshot(c, r) -> dict:
    m = r.hgetall(b"snell:metrics")
    busy, total = machine_busy_s()
    return {"t": time.perf_counter(), "tasks": int(m.get(b"tasks_done", 0)), "redis_cpu": redis_cpu_s(r),
            "coord_cpu": sum(process_cpu_s(x.proc.pid) for x in c.coordinators), "busy": busy, "total": total}


def run_one(c, r, env: Env, n: int, tile: int, image: int, warmup: float, window: float,
            report_each: bool = False, batch: int = BATCH) -> dict:
    job = {"scene": {"camera": {"width": image, "height": image}, "shapes": [{"sphere": {"radius": 1}}]},
           "renders": [{"name": "pt", "integrator": "pt", "spp": 1 << 20}], "tile_size": tile}
    resp = c.submit(job)
    resp.raise_for_status()
    job_id = resp.json()["id"]
    out = env.work / "queue-sim"
    out.mkdir(parents=True, exist_ok=True)
    procs = []
    for i in range(2):
        coordinator = c.coordinators[i % len(c.coordinators)]
        path = out / f"sim-{n}-{tile}-{len(c.coordinators)}-{i}.json"
        for stale in (path, path.with_suffix(".ready"), path.with_suffix(".stop")):
            stale.unlink(missing_ok=True)
        argv = [sys.executable, "-m", "harness.queue_sim", "--address", coordinator.grpc_address,
                "--token", c.tokens["worker"], "--clients", str(n // 2 + (n % 2 if i == 0 else 0)),
                "--name", f"sim{i}", "--out", str(path), "--batch", str(batch)] + (["--report-each"] if report_each else [])
        procs.append((subprocess.Popen(argv, cwd=REPO / "tests" / "bench", env=cluster_module().child_env()),
                      path))
    deadline = time.monotonic() + 120
    while not all(path.with_suffix(".ready").exists() for _, path in procs):  # every simulator is calling
        if time.monotonic() > deadline:
            raise TimeoutError("the simulators did not start")
        time.sleep(0.05)
    time.sleep(warmup)
    a = snapshot(c, r)
    for _, path in procs:
        path.with_suffix(".measure").write_text("")
    time.sleep(window)
    b = snapshot(c, r)
    sims = []
    for p, path in procs:
        path.with_suffix(".stop").write_text("")
    for p, path in procs:
        p.wait(60)
        sims.append(json.loads(path.read_text()))
    import httpx
    httpx.delete(f"{c.url}/api/v1/jobs/{job_id}", headers=c.headers(), timeout=30)
    tasks = b["tasks"] - a["tasks"]
    leases = [x for s in sims for x in s["lease_ms"]]
    return {"coordinators": len(c.coordinators), "workers": n, "tile_size": tile, "tasks": tasks, "batch": batch,
            "reports": "each" if report_each else "batched",
            "tasks_per_s": tasks / (b["t"] - a["t"]),
            "lease_p50_ms": percentile(leases, 0.5), "lease_p99_ms": percentile(leases, 0.99),
            "coordinator_cpu_ms_per_task": 1000 * (b["coord_cpu"] - a["coord_cpu"]) / max(tasks, 1),
            "redis_cpu_ms_per_task": 1000 * (b["redis_cpu"] - a["redis_cpu"]) / max(tasks, 1),
            "machine_busy": (b["busy"] - a["busy"]) / max(b["total"] - a["total"], 1e-9),
            "sim_errors": sum(s["errors"] for s in sims)}


def scaling(env: Env) -> dict:
    cluster = cluster_module()
    cfg = SMOKE if env.smoke else {"sizes": SIZES, "tiles": TILES, "image": IMAGE, "warmup": WARMUP_S,
                                   "window": WINDOW_S}
    logs = env.work / "queue-sim" / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    rows = []
    for coordinators in (1, 2):
        # quota_work=0: the simulated job is meant never to finish within the window.
        with cluster.Cluster(logs, coordinators=coordinators, log_level="warning", lease_timeout_s=10.0, quota_work=0,
                             heartbeat_ms=HEARTBEAT_MS) as c:
            c.wait_parsers_ready()  # their start-up would count in the first run's machine CPU
            r = c.redis.client()
            for tile in cfg["tiles"]:
                # The baseline, one coordinator: the same load with one Report call per result.
                runs = [(n, False) for n in cfg["sizes"]] + ([(cfg["sizes"][0], True)] if coordinators == 1 else [])
                for n, report_each in runs:
                    row = run_one(c, r, env, n, tile, cfg["image"], cfg["warmup"], cfg["window"], report_each)
                    rows.append(row)
                    env.say(f"  {coordinators} coordinator(s), {n} workers, tile {tile}, reports {row['reports']}: "
                            f"{row['tasks_per_s']:.0f} tasks/s, lease p50 {row['lease_p50_ms']:.1f} ms "
                            f"p99 {row['lease_p99_ms']:.1f} ms, coordinator {row['coordinator_cpu_ms_per_task']:.3f} "
                            f"ms/task, redis {row['redis_cpu_ms_per_task']:.3f} ms/task")
    rate = thread_rate(env)
    return {"rows": rows, "capacity": capacity(rows), "batch": BATCH, "image_size": cfg["image"],
            "thread_paths_per_s": rate, "feed": feed(capacity(rows), rate), "map_share": map_share(env),
            "cancel": cancel_latency(env), "staging": staging_costs(env),
            "floor": transport_floor.floor(env, cfg["tiles"])}


STAGING_KB = (17, 70, 278)  # a tile-16, 32 and 64 result's sums (68 bytes a pixel)


def staging_costs(env: Env, calls: int = 300) -> list[dict]:
    """Redis's CPU for one blob of a result's size sent through a script's arguments (a
    script that stores it with HSET, as the commit script would) against a plain HSET of
    it (a staged blob) and that HSET plus a script that takes only its name, on a
    redis-server of its own: the rule behind commit.STAGE_BYTES."""
    import os

    import redis
    cluster = cluster_module()
    logs = env.work / "queue-sim" / "staging"
    logs.mkdir(parents=True, exist_ok=True)
    server = cluster.RedisServer(logs)
    rows = []
    try:
        r = server.client()
        store = r.register_script("redis.call('HSET', KEYS[1], ARGV[1], ARGV[2]) return 1")
        adopt = r.register_script("if redis.call('HEXISTS', KEYS[1], ARGV[1]) == 1 then "
                                  "redis.call('HSET', KEYS[1], 'state', ARGV[1]) end return 1")
        for kb in STAGING_KB:
            blob = os.urandom(kb << 10)
            ways = {"script_argument": lambda i: store(keys=["a"], args=[f"t{i % 16}", blob]),
                    "hset": lambda i: r.hset("b", f"t{i % 16}", blob)}

            def staged(i):
                pipe = r.pipeline(transaction=False)
                pipe.hset("c", f"t{i % 16}", blob)
                adopt(keys=["c"], args=[f"t{i % 16}"], client=pipe)
                pipe.execute()
            ways["hset_then_script"] = staged
            row = {"kb": kb}
            for name, way in ways.items():
                way(0)  # the script loaded
                before = redis_cpu_s(r)
                for i in range(calls // (4 if env.smoke else 1)):
                    way(i)
                row[f"{name}_ms"] = 1000 * (redis_cpu_s(r) - before) / (calls // (4 if env.smoke else 1))
            rows.append(row)
    except redis.RedisError as e:
        return [{"error": str(e)}]
    finally:
        server.stop()
    return rows


# The job the service bench runs (Cornell 256^2, 64 spp): what a worker's tasks cost in it.
FEED_JOB = {"size": 256, "spp": 64}


def thread_rate(env: Env) -> float:
    """Camera paths per second of one render thread on this machine (Cornell, the CLI)."""
    scene = scene_variant("cornell", env.work, 128, 128)
    stats = render(env, scene, "pt", 4 if env.smoke else 16, env.work / "queue-rate.exr", threads=1)
    return 128 * 128 * (4 if env.smoke else 16) / stats["seconds"]


def feed(cap: dict, paths_per_s: float) -> dict:
    """Worker threads one coordinator core (and one Redis core) keeps busy, per tile size:
    its tasks/s capacity times how long one thread takes over an average task of FEED_JOB
    (tasks = tiles x passes; passes double up to the cap, service/queue/schedule.py), and
    over a full-size task of task_paths paths (the steady state of long renders)."""
    sys.path.insert(0, str(REPO / "service" / "coordinator"))
    from snell_service.core.config import Settings
    from snell_service.queue.schedule import Schedule, pass_cap
    task_paths = Settings().task_paths
    out = {}
    for tile, c in cap.items():
        size, spp = FEED_JOB["size"], FEED_JOB["spp"]
        sched = Schedule.of(pass_cap("pt", tile * tile, task_paths), "spp", spp, None, None, None)
        tasks = (-(-size // tile)) ** 2 * sched.passes()
        avg_task_s = size * size * spp / tasks / paths_per_s
        full_task_s = sched.cap * tile * tile / paths_per_s
        out[tile] = {"avg_task_thread_s": avg_task_s, "full_task_thread_s": full_task_s,
                     "threads_per_coordinator_core": c["coordinator_tasks_per_core_s"] * avg_task_s,
                     "threads_per_redis_core": c["redis_tasks_per_core_s"] * avg_task_s,
                     "threads_per_coordinator_core_full_tasks": c["coordinator_tasks_per_core_s"] * full_task_s}
    return out


def report_section(q: dict) -> list[str]:
    from .report import table
    rows = q["rows"]
    out = ["## 6. Queue scaling, simulated", "",
           f"Simulated workers (asyncio gRPC clients in two processes, leasing {q['batch']} tasks at a time and "
           "reporting their results in ReportMany calls as a worker's short tasks do (up to 16 results and 1 MiB a "
           "call), heartbeating every 2 s, "
           "real-sized synthetic results, no rendering) against one and two "
           f"coordinators on one Redis, {q['image_size']}^2 pt job, on this machine's 2 shared cores (simulators, "
           "coordinators and Redis compete for them, so tasks/s is what 2 cores gave; CPU per task is the figure "
           "that carries over).", "",
           table(["coordinators", "workers", "tile", "reports", "tasks/s", "lease p50 ms", "lease p99 ms",
                  "coordinator CPU ms/task", "Redis CPU ms/task", "machine CPU busy"],
                 [[r["coordinators"], r["workers"], r["tile_size"], r.get("reports", "batched"), r["tasks_per_s"],
                   r["lease_p50_ms"], r["lease_p99_ms"], r["coordinator_cpu_ms_per_task"],
                   r["redis_cpu_ms_per_task"], _percent(r.get("machine_busy"))] for r in rows]), "",
           *batching_lines(rows),
           *floor_lines(q.get("floor") or [], rows),
           f"What one core of each can feed, from the CPU per task above and one render thread's rate here "
           f"({q['thread_paths_per_s'] / 1e6:.3f} M camera paths/s, Cornell): average task of the Cornell 256^2 "
           "64 spp job, and a full-size task (the cap, long renders):", "",
           table(["tile", "coordinator tasks/s per core", "Redis tasks/s per core", "two coordinators / one",
                  "machine CPU busy, two", "two / one with a core each (Redis the limit)",
                  "thread-s per avg task", "threads fed per coordinator core", "threads fed per Redis core",
                  "threads fed per coordinator core, full tasks"],
                 [[t, c["coordinator_tasks_per_core_s"], c["redis_tasks_per_core_s"], c["two_over_one"],
                   _percent(c.get("machine_busy_two")), c.get("two_over_one_own_cores"),
                   q["feed"][t]["avg_task_thread_s"], q["feed"][t]["threads_per_coordinator_core"],
                   q["feed"][t]["threads_per_redis_core"], q["feed"][t]["threads_per_coordinator_core_full_tasks"]]
                  for t, c in q["capacity"].items()]), "",
           "Two coordinators over one, measured, is what the 2 cores gave: 'machine CPU busy' is the share of "
           "both cores in use during the window (every process, from /proc/stat), and near 100% the cores, not "
           "Redis, are the limit. With a core for each coordinator and one for Redis (single-threaded), N "
           "coordinators give N times one's tasks/s until Redis's core is full: min(N x coordinator tasks/s per "
           "core, Redis tasks/s per core), from the CPU per task measured above.", ""]
    staging = [x for x in q.get("staging") or [] if "kb" in x]
    if staging:
        out += ["Redis CPU for one result's sums, sent through the commit script's arguments, against staged (a "
                "plain HSET, and the script then takes only the field's name; queue/commit.py staged_commit, which "
                "stages blobs from 64 KB):", "",
                table(["KB", "through a script's arguments, ms", "HSET alone, ms", "HSET + script by name, ms"],
                      [[x["kb"], x["script_argument_ms"], x["hset_ms"], x["hset_then_script_ms"]] for x in staging]),
                ""]
    cancel = q.get("cancel")
    if cancel:
        out += [f"Cancel of a {cancel['size']}^2 job of {cancel['renders']} renders with {cancel['tasks_queued']} "
                f"tasks queued: DELETE answered in {cancel['cancel_s']:.3f} s (client side), and the next "
                f"heartbeat of its leases in {cancel['heartbeat_after_cancel_s']:.3f} s said "
                f"\"{cancel['heartbeat_says']}\". Submitting it (queueing those tasks) took {cancel['submit_s']:.2f} s.",
                ""]
    share = q.get("map_share")
    if share:
        out += ["Shipping a built photon map instead of building it again: its build time (`snell info --integrator "
                "pm`, 100000 photons) against moving its bytes twice (the builder's upload and another worker's "
                f"download), on loopback through GetBlob ({share['transfer_s'] * 1000:.0f} ms for the largest map) "
                "and on a 1 Gbit/s link (bytes / 125 MB/s):", "",
                table(["scene", "map MB", "build s, 1 thread", "build s, 2 threads", "share s, loopback",
                       "share s, 1 Gbit/s", "share / rebuild, 1 Gbit/s, 2 threads"],
                      [[r["scene"], r["map_bytes"] / 1e6, r["build_s_1_thread"], r["build_s_2_threads"],
                        r["share_s_loopback"], r["share_s_1gbit"], r["share_over_rebuild_1gbit_2_threads"]]
                       for r in share["rows"]]), "",
                "Sharing pays only when the extra builds it saves exceed its transfers: with m maps built per "
                "pass, build time b and transfer time t, when (m - 1)(b - t) > t, i.e. m > 1 + t / (b - t) (every "
                "map must be uploaded, since nobody knows in advance which pass will be stolen from, and each steal "
                "still downloads it). Break-even m for these rows: "
                + ", ".join(f"{r['scene']} {break_even(r):.2f} at 1 Gbit/s" for r in share["rows"])
                + ". Pass affinity keeps m at about 1 (the target is <= 1.2 with 2 workers; the tests see 1.0), "
                "at or below those break-evens even as measured here, where every build ran several times slower "
                "than on an idle machine (compare section 2's photon build rates); builds also get faster with more "
                "threads while transfers do not, and shared maps would hold 6-9 MB of Redis memory per pass in "
                "flight. So workers rebuild a map when they steal, which is what the service does.", ""]
    return out


def floor_lines(floor: list[dict], rows: list[dict]) -> list[str]:
    """The coordinator's CPU per task beside what moving a result's bytes costs (harness/transport_floor.py)."""
    from .report import table
    if not floor:
        return []
    measured = {}
    for r in rows:
        if r["coordinators"] == 1 and r.get("reports", "batched") == "batched":
            measured.setdefault(r["tile_size"], []).append(r["coordinator_cpu_ms_per_task"])
    return ["The floor under the coordinator's CPU per task: moving a result's bytes, same run "
            "(harness/transport_floor.py). Receive: a grpc.aio server with the coordinator's limits and a ReportMany "
            "that does nothing (the request is never parsed), fed the simulators' ReportBatch messages; its process "
            "CPU per result. Write and read: redis-py's CPU for an HSET of the result's packed sums and for an HGET "
            "of them, a call's results in one pipeline (the staged writes, and the reads of tiles the coordinator's "
            "cache does not hold: this job's 285 MB of sums never fit its 64 MB, as no render that big does).", "",
            table(["tile", "result KB", "results per ReportMany", "receive ms/result", "write ms/result",
                   "read ms/result", "floor ms/result", "coordinator CPU ms/task, one coordinator",
                   "coordinator / floor"],
                  [[f["tile_size"], f["result_kb"], f["results_per_call"], f["receive_ms"], f["write_ms"],
                    f.get("read_ms"), f["floor_ms"], _range(measured.get(f["tile_size"], [])),
                    _range([m / f["floor_ms"] for m in measured.get(f["tile_size"], [])])] for f in floor]), ""]


def _range(xs: list[float]) -> str:
    return "–" if not xs else f"{min(xs):.3g}" if len(xs) == 1 else f"{min(xs):.3g}–{max(xs):.3g}"


def _percent(x: float | None) -> str:
    return "–" if x is None else f"{100 * x:.0f}%"


def batching_lines(rows: list[dict]) -> list[str]:
    """Coordinator CPU per task with one Report per result over one ReportMany per lease, same run."""
    out = []
    for each in (r for r in rows if r.get("reports") == "each"):
        batched = next((r for r in rows if r.get("reports", "batched") == "batched" and r["coordinators"] == 1
                        and (r["workers"], r["tile_size"]) == (each["workers"], each["tile_size"])), None)
        if batched:
            out.append(f"Reports batched per lease, {each['workers']} workers, tile {each['tile_size']}: coordinator "
                       f"CPU per task {batched['coordinator_cpu_ms_per_task']:.3g} ms against "
                       f"{each['coordinator_cpu_ms_per_task']:.3g} ms with a Report per result "
                       f"({each['coordinator_cpu_ms_per_task'] / max(batched['coordinator_cpu_ms_per_task'], 1e-9):.2f}x)"
                       ", same run.")
    return out + ([""] if out else [])


def capacity(rows: list[dict]) -> dict:
    """Tasks per second one coordinator core and one Redis core can sustain, per tile
    size, from the CPU they spent per task at the largest N with one coordinator."""
    out = {}
    rows = [r for r in rows if r.get("reports", "batched") == "batched"]
    for tile in sorted({r["tile_size"] for r in rows}):
        one = [r for r in rows if r["tile_size"] == tile and r["coordinators"] == 1]
        two = [r for r in rows if r["tile_size"] == tile and r["coordinators"] == 2]
        best1, best2 = max(one, key=lambda r: r["tasks_per_s"]), max(two, key=lambda r: r["tasks_per_s"], default=None)
        coord = 1000 / max(best1["coordinator_cpu_ms_per_task"], 1e-9)
        redis = 1000 / max(best1["redis_cpu_ms_per_task"], 1e-9)
        out[tile] = {"coordinator_tasks_per_core_s": coord, "redis_tasks_per_core_s": redis,
                     "two_over_one": best2["tasks_per_s"] / best1["tasks_per_s"] if best2 else None,
                     "machine_busy_two": best2.get("machine_busy") if best2 else None,
                     # With a core each (the coordinators are stateless, Redis is single-threaded):
                     # two coordinators give twice one's tasks/s until Redis's core is the limit.
                     "two_over_one_own_cores": min(2 * coord, redis) / min(coord, redis)}
    return out


# --- the simulator process ---------------------------------------------------------------------------------

def report_batches(results: list) -> list[list]:
    """Results in ReportMany calls as the worker's reporter groups them: in order, up to
    REPORT_RESULTS a call and REPORT_BYTES (a larger result goes alone)."""
    out, size = [], 0
    for res in results:
        n = res.ByteSize()
        if not out or len(out[-1]) == REPORT_RESULTS or size + n > REPORT_BYTES:
            out.append([])
            size = 0
        out[-1].append(res)
        size += n
    return out


def synthetic_result(task, payloads: dict):
    """A real-sized TileResult for a task (the sums of every pixel, as bytes), its
    payloads kept in `payloads` by shape, so that a simulator builds each once."""
    import numpy as np
    import queue_pb2
    import scene_pb2
    from snell_service.queue.estimate import REPLICAS, replica_counts
    pixels, n = task.tile.width * task.tile.height, task.count
    if (pixels, n, task.first % REPLICAS) not in payloads:
        payloads[(pixels, n, task.first % REPLICAS)] = (
            np.full(3 * pixels, 0.5 * n, "<f8").tobytes(), np.full(3 * pixels, 0.25 * n, "<f8").tobytes(),
            np.full(pixels, n, "<u4").tobytes(),
            np.tile(1.5 * replica_counts(task.first, n), pixels).astype("<f8").tobytes())
    s, q, k, rs = payloads[(pixels, n, task.first % REPLICAS)]
    return queue_pb2.TileResult(lease_id=task.lease_id, job_id=task.job_id, render_name=task.render_name,
                                tile=task.tile, first=task.first, count=n, attempt=task.attempt, sum=s, sum_sq=q,
                                samples=k, replica_sum=rs, stats=scene_pb2.RenderStats(seconds=0.0),
                                **{"pass": getattr(task, "pass")})


async def simulate(args) -> dict:
    import grpc
    import queue_pb2
    import queue_pb2_grpc
    metadata = [("authorization", f"Bearer {args.token}")]
    lease_ms, errors, payloads, state = [], [0], {}, {"stop": False, "measure": False, "started": 0}
    files = {name: args.out.with_suffix("." + name) for name in ("ready", "measure", "stop")}

    async def watch() -> None:  # the driver says when to measure and when to stop, by files
        limit = time.monotonic() + 300
        while not state["stop"]:
            await asyncio.sleep(0.05)
            if state["started"] == args.clients:
                files["ready"].write_text("")
            state["measure"] = files["measure"].exists()
            state["stop"] = files["stop"].exists() or time.monotonic() > limit

    def result_for(task):
        return synthetic_result(task, payloads)

    async def worker(channel, i: int) -> None:
        stub = queue_pb2_grpc.TileQueueStub(channel)
        me = queue_pb2.WorkerInfo(worker_id=f"{args.name}-{i}", host="sim", threads=1, version="sim")
        held: list = []

        async def heartbeats():
            while not state["stop"]:
                await asyncio.sleep(HEARTBEAT_MS / 1000)
                if held:
                    refs = [queue_pb2.LeaseRef(lease_id=t.lease_id, attempt=t.attempt) for t in held]
                    try:
                        await stub.Heartbeat(queue_pb2.HeartbeatRequest(worker=me, leases=refs), metadata=metadata,
                                             timeout=10)
                    except grpc.RpcError:
                        errors[0] += 1
        beat = asyncio.create_task(heartbeats())
        first = True
        while not state["stop"]:
            try:
                t0, measuring = time.perf_counter(), state["measure"]
                reply = await stub.Lease(queue_pb2.LeaseRequest(worker=me, wait_ms=1000, max_tasks=args.batch),
                                         metadata=metadata, timeout=10)
                if measuring:
                    lease_ms.append(1000 * (time.perf_counter() - t0))
                if first:
                    state["started"] += 1
                    first = False
                held[:] = list(reply.tasks)
                results = [result_for(task) for task in held]
                for res in results:
                    res.worker_id = me.worker_id
                if args.report_each:
                    for res in results:
                        await stub.Report(res, metadata=metadata, timeout=10)
                else:  # the results of a lease share calls, as a real worker's short tasks do
                    for batch in report_batches(results):
                        await stub.ReportMany(queue_pb2.ReportBatch(results=batch), metadata=metadata, timeout=10)
                held.clear()
            except grpc.RpcError:
                errors[0] += 1
                await asyncio.sleep(0.05)
        beat.cancel()

    opts = [("grpc.max_send_message_length", 16 << 20)]
    async with grpc.aio.insecure_channel(args.address, options=opts) as channel:
        watcher = asyncio.create_task(watch())
        await asyncio.gather(*(worker(channel, i) for i in range(args.clients)))
        await watcher
    return {"lease_ms": lease_ms, "errors": errors[0]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--address", required=True)
    ap.add_argument("--token", required=True)
    ap.add_argument("--clients", type=int, required=True)
    ap.add_argument("--name", required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--batch", type=int, default=BATCH, help="tasks asked for per Lease")
    ap.add_argument("--report-each", action="store_true", help="one Report call per result (the baseline)")
    args = ap.parse_args()
    sys.path.insert(0, str(cluster_module().GEN_PYTHON))
    args.out.write_text(json.dumps(asyncio.run(simulate(args))))


if __name__ == "__main__":
    main()


# --- would shipping a built photon map beat building it again? -------------------------------------------

MAP_SCENES = ("cornell", "underwater")


def map_build_seconds(env: Env, scene: str, threads: int) -> tuple[float, int]:
    """(seconds to build pass 1's photon map, its bytes) by `snell info --integrator pm`."""
    import re
    argv = [str(env.cli), "info", str(scene_variant(scene, env.work)), "--integrator", "pm"]
    if threads == 1:
        argv = ["taskset", "-c", str(min(os.sched_getaffinity(0))), *argv]
    out = subprocess.run(argv, capture_output=True, text=True, timeout=300, check=True).stdout
    m = re.search(r"photon map\s+\d+ photons emitted, \d+ stored, ([\d.]+) MB, build ([\d.]+)s", out)
    return float(m[2]), int(float(m[1]) * 1e6)


def map_transfer_seconds(env: Env, size: int, repeats: int = 5) -> float:
    """Seconds to move `size` bytes from Redis to a worker through the coordinator's
    GetBlob (the way a shared map would travel), on loopback: the median of `repeats`."""
    cluster = cluster_module()
    sys.path.insert(0, str(cluster.GEN_PYTHON))
    sys.path.insert(0, str(REPO / "tests" / "service"))
    from queue_client import QueueClient
    line = b"v 0.123456 0.654321 0.111111\n"
    mesh = line * (size // len(line)) + b"f 1 2 3\n"
    logs = env.work / "map-share"
    logs.mkdir(parents=True, exist_ok=True)
    with cluster.Cluster(logs, log_level="warning") as c:
        job = {"scene": {"camera": {"width": 16, "height": 16}, "shapes": [{"mesh": {"file": "m.obj"}}]},
               "renders": [{"name": "pt", "integrator": "pt", "spp": 1}], "tile_size": 16}
        c.submit(job, files={"m.obj": mesh}).raise_for_status()
        w = QueueClient(c.coordinator.grpc_address, "map-share", token=c.tokens["worker"])
        task = w.lease(wait_ms=2000)
        sha = w.get_scene(task).blobs[0]
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            assert len(w.get_blob(task, sha)) == len(mesh)
            times.append(time.perf_counter() - t0)
        w.close()
    return sorted(times)[len(times) // 2]


def break_even(row: dict) -> float:
    """Maps built per pass above which sharing a map beats rebuilding it (1 Gbit/s, 2 threads)."""
    t, b = row["share_s_1gbit"] / 2, row["build_s_2_threads"]
    return float("inf") if b <= t else 1 + t / (b - t)


def map_share(env: Env) -> dict:
    rows = []
    for scene in MAP_SCENES[:1] if env.smoke else MAP_SCENES:
        build1, size = map_build_seconds(env, scene, 1)
        build2, _ = map_build_seconds(env, scene, 2)
        rows.append({"scene": scene, "map_bytes": size, "build_s_1_thread": build1, "build_s_2_threads": build2})
    transfer = map_transfer_seconds(env, max(r["map_bytes"] for r in rows))
    for r in rows:
        # Sharing = the builder's upload plus the other worker's download (each about one transfer),
        # against the second build it saves; on a 1 Gbit/s link a transfer takes at least bytes / 125 MB/s.
        r["share_s_loopback"] = 2 * transfer * r["map_bytes"] / max(x["map_bytes"] for x in rows)
        r["share_s_1gbit"] = 2 * r["map_bytes"] / 125e6
        r["share_over_rebuild_1gbit_2_threads"] = r["share_s_1gbit"] / r["build_s_2_threads"]
    return {"rows": rows, "transfer_s": transfer}


# --- cancel of a big job ------------------------------------------------------------------------------------

def cancel_latency(env: Env) -> dict:
    """DELETE of a 4096^2 job of 8 renders (65536 tasks queued, a few leased), client side,
    and the submit that queued them."""
    import httpx
    cluster = cluster_module()
    sys.path.insert(0, str(cluster.GEN_PYTHON))
    sys.path.insert(0, str(REPO / "tests" / "service"))
    from queue_client import QueueClient
    size, renders = (512, 2) if env.smoke else (4096, 8)
    logs = env.work / "cancel"
    logs.mkdir(parents=True, exist_ok=True)
    with cluster.Cluster(logs, log_level="warning", quota_work=0) as c:  # 1.3e11 pixel-samples: over any quota
        job = {"scene": {"camera": {"width": size, "height": size}, "shapes": [{"sphere": {"radius": 1}}]},
               "tile_size": 64, "renders": [{"name": f"r{i}", "integrator": "pt", "spp": 1000} for i in range(renders)]}
        t0 = time.perf_counter()
        resp = c.submit(job)
        submit_s = time.perf_counter() - t0
        resp.raise_for_status()
        w = QueueClient(c.coordinator.grpc_address, "cancel", token=c.tokens["worker"])
        held = w.lease_many(4, wait_ms=1000)
        queued = c.metrics()["snell_tasks_queued"]
        t0 = time.perf_counter()
        httpx.delete(f"{c.url}/api/v1/jobs/{resp.json()['id']}", headers=c.headers(), timeout=60).raise_for_status()
        cancel_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        states = w.heartbeat_all(held)
        heartbeat_s = time.perf_counter() - t0
        w.close()
    return {"size": size, "renders": renders, "tasks_queued": int(queued), "submit_s": submit_s,
            "cancel_s": cancel_s, "heartbeat_after_cancel_s": heartbeat_s,
            "heartbeat_says": states[0].reason if states else None}
