"""The queue part's floor: what a coordinator must spend per result just to move its
bytes, whatever it does with them.

A result's sums are 68 bytes a pixel (278 KB at tile 64). Every result is received
over gRPC and its merged sums are written to Redis, so the coordinator's CPU per task
(queue_sim) cannot fall below the cost of those two moves. Measured here, in the same
run and on the same cores as the simulated queue:

- receive: a grpc.aio server with the coordinator's message limit and a ReportMany
  handler that does nothing (no parse: the request stays bytes), fed the simulators'
  real-sized ReportBatch messages (as the worker's reporter groups them) by 4
  concurrent callers in this process; the server process's CPU per result;
- write and read: a redis-py asyncio client's CPU for an HSET of the result's packed
  sums, and for an HGET of them, a call's results in one pipeline (the staged writes
  and read_tiles of queue/commit.py), to a redis-server of its own.

Run alone: python -m harness.transport_floor --serve PORT_FILE is the server's process."""
import argparse
import asyncio
import sys
import time
from pathlib import Path
from types import SimpleNamespace

from .common import Env, REPO, cluster_module

SERVICE, METHOD = "snell.v1.TileQueue", "ReportMany"
CONCURRENT_CALLS = 4
CALLS, SMOKE_CALLS = 400, 40
WARMUP_CALLS = 20


def report_batch_bytes(tile: int) -> tuple[bytes, int, int]:
    """(a serialized ReportBatch of tile-sized results, results in it, one result's packed
    sums in bytes): the first call a simulator's lease of queue_sim.BATCH tasks makes."""
    from . import queue_sim
    sys.path.insert(0, str(cluster_module().GEN_PYTHON))
    sys.path.insert(0, str(REPO / "service" / "coordinator"))
    import queue_pb2
    from snell_service.queue.estimate import packed_size
    payloads: dict = {}
    tasks = [SimpleNamespace(tile=queue_pb2.Rect(x=0, y=0, width=tile, height=tile), count=1, first=i,
                             lease_id=f"sim:0:{i}:0:1.{'0' * 32}", job_id="sim", render_name="pt", attempt=1,
                             **{"pass": 0}) for i in range(queue_sim.BATCH)]
    batch = queue_sim.report_batches([queue_sim.synthetic_result(t, payloads) for t in tasks])[0]
    return queue_pb2.ReportBatch(results=batch).SerializeToString(), len(batch), packed_size(tile * tile)


async def serve(port_file: Path) -> None:
    import grpc
    sys.path.insert(0, str(REPO / "service" / "coordinator"))
    from snell_service.grpc_server import MAX_REPORT

    async def report_many(request: bytes, context) -> bytes:
        return b""
    server = grpc.aio.server(options=[("grpc.max_receive_message_length", MAX_REPORT)])
    server.add_generic_rpc_handlers((grpc.method_handlers_generic_handler(
        SERVICE, {METHOD: grpc.unary_unary_rpc_method_handler(report_many)}),))
    port = server.add_insecure_port("127.0.0.1:0")
    await server.start()
    port_file.write_text(str(port))
    await server.wait_for_termination()


async def _receive_cpu_s(address: str, message: bytes, calls: int, pid: int) -> float:
    """The server process's CPU seconds over `calls` calls of `message`, after a warm-up
    on the same channel (its connection and HTTP/2 windows are then settled)."""
    import grpc
    from .queue_sim import process_cpu_s
    async with grpc.aio.insecure_channel(address, options=[("grpc.max_send_message_length", 16 << 20)]) as channel:
        call = channel.unary_unary(f"/{SERVICE}/{METHOD}")

        async def callers(total: int) -> None:
            async def caller(n: int) -> None:
                for _ in range(n):
                    await call(message, timeout=30)
            await asyncio.gather(*(caller(total // CONCURRENT_CALLS) for _ in range(CONCURRENT_CALLS)))
        await callers(WARMUP_CALLS)
        before = process_cpu_s(pid)
        await callers(calls)
        return process_cpu_s(pid) - before


def receive_ms(env: Env, messages: dict[int, tuple[bytes, int, int]]) -> dict[int, float]:
    """Tile -> the floor server's CPU ms per result received."""
    import subprocess
    cluster = cluster_module()
    out_dir = env.work / "transport-floor"
    out_dir.mkdir(parents=True, exist_ok=True)
    port_file = out_dir / "port"
    port_file.unlink(missing_ok=True)
    proc = subprocess.Popen([sys.executable, "-m", "harness.transport_floor", "--serve", str(port_file)],
                            cwd=REPO / "tests" / "bench", env=cluster.child_env())
    try:
        cluster.wait_until(port_file.exists, 60, "the floor server")
        address = f"127.0.0.1:{port_file.read_text()}"
        calls = SMOKE_CALLS if env.smoke else CALLS
        return {tile: 1000 * asyncio.run(_receive_cpu_s(address, message, calls, proc.pid)) / (calls * results)
                for tile, (message, results, _) in messages.items()}
    finally:
        proc.kill()  # ours, by its handle
        proc.wait(30)


async def _moves(url: str, blob: bytes, per_call: int, calls: int) -> tuple[float, float]:
    """The client's CPU ms per blob to write it and to read it back, per_call at a time
    in one pipeline (as a commit stages a ReportMany's results, and read_tiles reads the
    tiles the coordinator's cache does not hold: queue/commit.py)."""
    import redis.asyncio as aioredis
    r = aioredis.Redis.from_url(url)
    view = memoryview(blob)

    async def write() -> None:
        async with r.pipeline(transaction=False) as pipe:
            for i in range(per_call):
                pipe.hset("floor", f"t{i}", view)
            await pipe.execute()

    async def read() -> None:
        async with r.pipeline(transaction=False) as pipe:
            for i in range(per_call):
                pipe.hget("floor", f"t{i}")
            await pipe.execute()

    async def cpu_ms(step) -> float:
        for _ in range(WARMUP_CALLS):
            await step()
        before = time.thread_time()  # redis-py's asyncio client runs on this thread alone
        for _ in range(calls):
            await step()
        return 1000 * (time.thread_time() - before) / (calls * per_call)
    try:
        return await cpu_ms(write), await cpu_ms(read)
    finally:
        await r.aclose()


def redis_ms(env: Env, messages: dict[int, tuple[bytes, int, int]]) -> dict[int, tuple[float, float]]:
    """Tile -> the client's CPU ms to write one result's packed sums to Redis, and to read them."""
    import os
    server = cluster_module().RedisServer(env.work / "transport-floor")
    try:
        calls = SMOKE_CALLS if env.smoke else CALLS
        return {tile: asyncio.run(_moves(server.url, os.urandom(size), results, calls))
                for tile, (_, results, size) in messages.items()}
    finally:
        server.stop()


def floor(env: Env, tiles: tuple[int, ...]) -> list[dict]:
    """Per tile size: result KB, results per ReportMany, and the CPU ms per result of
    receiving it, writing its merged sums and reading a tile's sums back; the floor is
    their sum, the read included because the simulated job's accumulators (2048^2 at 68
    bytes a pixel: 285 MB) never fit the coordinator's cache (64 MB by default), so each
    merge of a later pass reads its tile from Redis, as any render that big does."""
    messages = {tile: report_batch_bytes(tile) for tile in tiles}
    receive, moves = receive_ms(env, messages), redis_ms(env, messages)
    return [{"tile_size": tile, "result_kb": size / 1024, "results_per_call": results,
             "receive_ms": receive[tile], "write_ms": moves[tile][0], "read_ms": moves[tile][1],
             "floor_ms": receive[tile] + moves[tile][0] + moves[tile][1]}
            for tile, (_, results, size) in messages.items()]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--serve", type=Path, required=True, help="serve, and write the port to this file")
    args = ap.parse_args()
    asyncio.run(serve(args.serve))


if __name__ == "__main__":
    main()
