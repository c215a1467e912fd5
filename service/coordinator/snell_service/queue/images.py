"""The current merged pixels of a render, or of one tile, read from the accumulators
(a tile shows the passes merged so far, in pass order)."""
import numpy as np
from redis.asyncio import Redis

from . import keys
from .estimate import CHANNELS, Accumulator, pixels
from .records import Job


async def tile_pixels(r: Redis, job: Job, name: str, tile: int) -> np.ndarray:
    x, y, w, h = job.tile_rect(tile)
    data = await r.hget(keys.accumulators(job.id, name), keys.acc_field(tile))
    return pixels(Accumulator.from_bytes(data, w * h), w, h)


async def render_pixels(r: Redis, job: Job, name: str) -> np.ndarray:
    """The whole image: every tile's accumulator, fetched in one HMGET."""
    fields = [keys.acc_field(t) for t in range(job.tiles)]
    accs = await r.hmget(keys.accumulators(job.id, name), fields) if fields else []
    image = np.zeros((job.height, job.width, len(CHANNELS)), np.float32)
    for tile, data in enumerate(accs):
        x, y, w, h = job.tile_rect(tile)
        image[y:y + h, x:x + w] = pixels(Accumulator.from_bytes(data, w * h), w, h)
    return image
