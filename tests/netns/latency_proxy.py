"""A TCP proxy that adds a fixed one-way delay in each direction, like `tc netem
delay` (which this kernel lacks): every chunk read is written to the other side
`delay_ms` after it arrived, in order, so a round trip costs 2 x delay_ms more
and throughput is not limited.

    python latency_proxy.py --listen 127.0.0.1:7000 --target 10.1.2.3:50051 --delay-ms 25

On SIGTERM it prints one line of totals (connections, bytes and chunks each way)
and exits. Run it inside a worker's namespace so that all of that worker's
traffic to its coordinator crosses it.
"""
import argparse
import asyncio
import signal
import time
from collections import Counter

totals: Counter = Counter()


async def pump(reader: asyncio.StreamReader, writer: asyncio.StreamWriter, delay_s: float, direction: str) -> None:
    """Copy reader to writer, each chunk delivered delay_s after it was read."""
    queue: asyncio.Queue = asyncio.Queue()

    async def deliver() -> None:
        while (item := await queue.get()) is not None:
            due, chunk = item
            await asyncio.sleep(max(0.0, due - time.monotonic()))
            writer.write(chunk)
            await writer.drain()
        await asyncio.sleep(max(0.0, delay_s))  # the FIN travels with the same delay
        if writer.can_write_eof():
            writer.write_eof()

    delivering = asyncio.create_task(deliver())
    try:
        while chunk := await reader.read(1 << 16):
            totals[f"{direction}_bytes"] += len(chunk)
            totals[f"{direction}_chunks"] += 1
            queue.put_nowait((time.monotonic() + delay_s, chunk))
    except (ConnectionError, OSError):
        pass
    queue.put_nowait(None)
    try:
        await delivering
    except (ConnectionError, OSError):
        pass


async def serve_one(client_r, client_w, target: tuple[str, int], delay_s: float) -> None:
    totals["connections"] += 1
    writers = [client_w]
    try:
        server_r, server_w = await asyncio.open_connection(*target)
        writers.append(server_w)
        await asyncio.gather(pump(client_r, server_w, delay_s, "up"), pump(server_r, client_w, delay_s, "down"))
    except OSError:
        pass
    except asyncio.CancelledError:  # shutting down: end quietly, the connections close below
        pass
    for w in writers:
        w.close()


def address(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    return host, int(port)


async def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--listen", type=address, required=True)
    p.add_argument("--target", type=address, required=True)
    p.add_argument("--delay-ms", type=float, required=True)
    args = p.parse_args()
    delay_s = args.delay_ms / 1000
    server = await asyncio.start_server(lambda r, w: serve_one(r, w, args.target, delay_s), *args.listen)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    print(f"proxy {args.listen[0]}:{args.listen[1]} -> {args.target[0]}:{args.target[1]}, "
          f"+{args.delay_ms:g} ms each way", flush=True)
    await stop.wait()
    server.close()
    print("totals " + " ".join(f"{k}={v}" for k, v in sorted(totals.items())), flush=True)


if __name__ == "__main__":
    asyncio.run(main())
