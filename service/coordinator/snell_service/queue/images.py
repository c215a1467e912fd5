"""The current merged pixels of a render, or of one tile, read from the accumulators."""
import numpy as np
from redis.asyncio import Redis

from .. import exr
from . import keys
from .estimate import Accumulator
from .records import Job


async def tile_pixels(r: Redis, job: Job, name: str, tile: int) -> np.ndarray:
    x, y, w, h = job.tile_rect(tile)
    acc = Accumulator.from_redis(await r.hgetall(keys.accumulator(job.id, name, tile)), w * h)
    return exr.pixels(acc.sum, acc.sum_sq, acc.samples, w, h)


async def render_pixels(r: Redis, job: Job, name: str) -> np.ndarray:
    """The whole image: every tile's accumulator, fetched in one pipeline."""
    async with r.pipeline(transaction=False) as pipe:
        for tile in range(job.tiles):
            pipe.hgetall(keys.accumulator(job.id, name, tile))
        accs = await pipe.execute()
    image = np.zeros((job.height, job.width, 7), np.float32)
    for tile, fields in enumerate(accs):
        x, y, w, h = job.tile_rect(tile)
        acc = Accumulator.from_redis(fields, w * h)
        image[y:y + h, x:x + w] = exr.pixels(acc.sum, acc.sum_sq, acc.samples, w, h)
    return image
