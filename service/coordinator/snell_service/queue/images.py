"""The current merged pixels of a render, or of one tile, read from the accumulators
(a tile shows the passes merged so far, in pass order)."""
import numpy as np
from redis.asyncio import Redis

from . import keys
from .estimate import CHANNELS, Accumulator, pixels
from .records import Job

MAX_REREADS = 32


async def tile_pixels(r: Redis, job: Job, name: str, tile: int) -> np.ndarray:
    x, y, w, h = job.tile_rect(tile)
    (data,) = await tile_sums(r, job, name, [tile])
    return pixels(Accumulator.from_bytes(data, w * h), w, h)


async def render_pixels(r: Redis, job: Job, name: str) -> np.ndarray:
    """The whole image: every tile's accumulator, fetched in two HMGETs."""
    image = np.zeros((job.height, job.width, len(CHANNELS)), np.float32)
    for tile, data in enumerate(await tile_sums(r, job, name, list(range(job.tiles)))):
        x, y, w, h = job.tile_rect(tile)
        image[y:y + h, x:x + w] = pixels(Accumulator.from_bytes(data, w * h), w, h)
    return image


async def tile_sums(r: Redis, job: Job, name: str, tiles: list[int]) -> list[bytes | None]:
    """The tiles' merged sums (None before a tile's first pass): their states name the
    fields (queue/keys.py, acc_field). A commit between the two reads deletes the field
    its state named; that tile is read again, from its new state (up to MAX_REREADS
    times: a tile commits a pass at most every few milliseconds)."""
    ak = keys.accumulators(job.id, name)
    out: dict[int, bytes | None] = {}
    todo = tiles
    for _ in range(MAX_REREADS):
        if not todo:
            return [out[t] for t in tiles]
        states = await r.hmget(ak, [keys.acc_state_field(t) for t in todo])
        fields = {t: keys.parse_acc_state(st).acc_field(t) for t, st in zip(todo, states)}
        named = [t for t in todo if fields[t]]
        values = await r.hmget(ak, [fields[t] for t in named]) if named else []
        out.update({t: None for t in todo if not fields[t]})
        out.update({t: v for t, v in zip(named, values) if v is not None})
        todo = [t for t, v in zip(named, values) if v is None]
    if todo:
        raise RuntimeError(f"tiles {todo[:4]} of {job.id}/{name} kept changing under {MAX_REREADS} reads")
    return [out[t] for t in tiles]
