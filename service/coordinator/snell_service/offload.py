"""Work proportional to the size of a request, kept off the event loop that serves
HTTP and gRPC, and bounded.

- Parsing and checking a big submission (JSON, protobuf, mesh hashing) holds the
  GIL for most of its time, so it runs in a small pool of processes (spawned,
  not forked: the coordinator has gRPC threads). Small ones run inline, where a
  process round trip would cost more than the work.
- A whole render's EXR (up to hundreds of MB of sums to read from Redis, merge
  and compress) is made in the same processes, which write it to a file that the
  loop streams. A tile's EXR, small, is encoded on a few threads.

At most `offload_queue` requests wait for either; more get a 429.
"""
import asyncio
import ctypes
import logging
import multiprocessing
import os
import signal
import tempfile
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import asynccontextmanager
from typing import Callable, TypeVar

import anyio.to_thread
from anyio import CapacityLimiter

from . import exr
from .api.uploads import submission_spec
from .core.config import Settings
from .core.redis import connect
from .errors import InputError
from .job_request import JobSpec, inspect_meshes
from .limits import TooMany
from .queue import images, keys
from .queue.estimate import REPLICAS, error_kind
from .queue.records import Job, Render

log = logging.getLogger("snell.offload")
T = TypeVar("T")


PR_SET_PDEATHSIG = 1


_STARTED = None  # in a pool process: the barrier every new process's warm-up call meets at
WARM_TIMEOUT_S = 120


def _start_parser(started) -> None:
    """The pool initializer: a pool process ends when the coordinator does, even when
    the coordinator is SIGKILLed, so that a killed coordinator leaves no parsers behind
    (each holds ~80 MB; test runs that kill coordinators leaked hundreds of them).
    The pool is created on the loop's thread, which lives as long as the process."""
    global _STARTED
    _STARTED = started
    libc = ctypes.CDLL("libc.so.6", use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
    if os.getppid() == 1:  # the coordinator died before prctl took effect
        os._exit(0)


def _warm() -> int:
    """One call for each new process, so its imports are done before a request needs
    it. The calls meet at a barrier: a process that finished its imports first cannot
    take every call while another still imports, so when all have returned, every
    process has started."""
    _STARTED.wait(WARM_TIMEOUT_S)
    return os.getpid()


def render_exr_file(settings: Settings, job: Job, name: str) -> str:
    """In a parsing process: read the render's accumulators from Redis, merge them and
    write the EXR to a temporary file; returns its path (the caller deletes it). The
    coordinator's loop then only streams a file."""
    async def pixels():
        r = connect(settings, "http")
        try:
            return await images.render_pixels(r, job, name), Render.from_redis(await r.hgetall(keys.render(job.id, name)))
        finally:
            await r.aclose()
    data, render = asyncio.run(pixels())
    meta = exr.error_metadata(render.rel_error, render.rel_error_interval, error_kind(render.integrator), REPLICAS)
    fd, path = tempfile.mkstemp(prefix="snell-", suffix=".exr")
    os.close(fd)
    try:
        exr.write(data, path, metadata=meta)
    except BaseException:
        os.unlink(path)
        raise
    return path


class Offload:
    def __init__(self, settings: Settings):
        self.settings = settings
        self._pool: ProcessPoolExecutor | None = None
        self._warming: list = []  # the pool's warm-up calls, one a process
        self._threads: CapacityLimiter | None = None
        self._waiting = 0

    def start(self) -> None:
        context = multiprocessing.get_context("spawn")
        self._pool = ProcessPoolExecutor(max_workers=self.settings.parse_processes, mp_context=context,
                                         initializer=_start_parser,
                                         initargs=(context.Barrier(self.settings.parse_processes),))
        self._warming = [self._pool.submit(_warm) for _ in range(self.settings.parse_processes)]
        self._threads = CapacityLimiter(self.settings.encode_threads)

    def ready(self) -> bool:
        """Whether every parsing process has started and done its imports (about a CPU
        second each): until then they compete with anything else on the machine."""
        return self._pool is not None and all(f.done() and f.exception() is None for f in self._warming)

    def close(self) -> None:
        """Stop the pool without waiting for a parse in progress: its processes are killed,
        as PR_SET_PDEATHSIG would kill them when the coordinator exits. Otherwise the exit
        waited for the biggest request in flight (concurrent.futures joins the pool's
        processes at exit: test_http_resilience, a stop mid-parse)."""
        if self._pool is not None:
            processes = list((self._pool._processes or {}).values())  # concurrent.futures has no public list
            self._pool.shutdown(wait=False, cancel_futures=True)
            for process in processes:
                process.kill()
            self._pool = None

    @asynccontextmanager
    async def _slot(self):
        if self._waiting >= self.settings.offload_queue:
            raise TooMany("", f"{self._waiting} large requests are being processed; try again shortly", 1)
        self._waiting += 1
        try:
            yield
        finally:
            self._waiting -= 1

    async def submission(self, content_type: str, body: bytes) -> JobSpec:
        """A submission's bytes to a checked JobSpec (api/uploads.py), off the loop when
        big; then its uploaded meshes imported as a worker will, always in a parsing
        process (a small file can hold costly polygons, and a mesh importer that
        crashes on hostile bytes takes down that process, not the coordinator)."""
        if len(body) < self.settings.offload_bytes or self._pool is None:
            spec = submission_spec(content_type, body, self.settings)
        else:
            spec = await self.in_process(submission_spec, content_type, body, self.settings)
        if spec.meshes:
            await self.in_process(inspect_meshes, [(f, name, spec.blobs[sha]) for f, name, sha in spec.meshes])
        return spec

    async def in_process(self, fn: Callable[..., T], *args) -> T:
        """fn(*args) in a parsing process (on a thread when the pool is not started)."""
        if self._pool is None:
            return await anyio.to_thread.run_sync(fn, *args)
        async with self._slot():
            try:
                return await asyncio.wrap_future(self._pool.submit(fn, *args))
            except BrokenProcessPool:  # a parser process died (killed, out of memory, crashed): start new ones
                log.error("a parsing process died; restarting the pool")
                self.close()
                self.start()
                raise InputError("", "the coordinator could not process this request; try again", 503) from None

    async def render_exr(self, job: Job, name: str) -> str:
        """The path of a temporary EXR file of the render's current image (see render_exr_file)."""
        async with self._slot():
            return await asyncio.wrap_future(self._pool.submit(render_exr_file, self.settings, job, name))

    async def in_thread(self, fn: Callable[..., T], *args, size: int | None = None) -> T:
        """fn(*args) on one of the bounded threads, or inline when `size` (the bytes
        it works on) is under offload_bytes."""
        if size is not None and size < self.settings.offload_bytes:
            return fn(*args)
        async with self._slot():
            return await anyio.to_thread.run_sync(fn, *args, limiter=self._threads)
