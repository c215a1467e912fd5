"""Work proportional to the size of a request, kept off the event loop that serves
HTTP and gRPC, and bounded.

- Parsing and checking a big submission (JSON, protobuf, mesh hashing) holds the
  GIL for most of its time, so it runs in a small pool of processes (spawned,
  not forked: the coordinator has gRPC threads). Small ones run inline, where a
  process round trip would cost more than the work.
- EXR encoding spends its time in OpenImageIO and zlib, which release the GIL,
  so it runs on a few threads.

At most `offload_queue` requests wait for either; more get a 429.
"""
import asyncio
import logging
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import asynccontextmanager
from typing import Callable, TypeVar

import anyio.to_thread
from anyio import CapacityLimiter

from .api.uploads import submission_spec
from .core.config import Settings
from .errors import InputError
from .job_request import JobSpec
from .limits import TooMany

log = logging.getLogger("snell.offload")
T = TypeVar("T")


def _warm() -> None:
    """Run once in each new process, so its imports are done before a request needs it."""


class Offload:
    def __init__(self, settings: Settings):
        self.settings = settings
        self._pool: ProcessPoolExecutor | None = None
        self._threads: CapacityLimiter | None = None
        self._waiting = 0

    def start(self) -> None:
        self._pool = ProcessPoolExecutor(max_workers=self.settings.parse_processes,
                                         mp_context=multiprocessing.get_context("spawn"))
        for _ in range(self.settings.parse_processes):
            self._pool.submit(_warm)
        self._threads = CapacityLimiter(self.settings.encode_threads)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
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
        """A submission's bytes to a checked JobSpec (api/uploads.py), off the loop when big."""
        if len(body) < self.settings.offload_bytes or self._pool is None:
            return submission_spec(content_type, body, self.settings)
        async with self._slot():
            try:
                return await asyncio.wrap_future(self._pool.submit(submission_spec, content_type, body,
                                                                   self.settings))
            except BrokenProcessPool:  # a parser process died (killed, out of memory): start new ones
                log.error("a parsing process died; restarting the pool")
                self.close()
                self.start()
                raise InputError("", "the coordinator could not process this request; try again", 503) from None

    async def in_thread(self, fn: Callable[..., T], *args, size: int | None = None) -> T:
        """fn(*args) on one of the bounded threads, or inline when `size` (the bytes
        it works on) is under offload_bytes."""
        if size is not None and size < self.settings.offload_bytes:
            return fn(*args)
        async with self._slot():
            return await anyio.to_thread.run_sync(fn, *args, limiter=self._threads)
