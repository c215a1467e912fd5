"""Job and render records as they sit in Redis hashes, decoded into typed objects."""
import json
import math
from dataclasses import dataclass, field

from . import keys
from .estimate import interval
from .schedule import Progress, Schedule
from .status import FINAL, JobStatus  # noqa: F401  (FINAL re-exported)


def text(fields: dict, name: str, default: str = "") -> str:
    v = fields.get(name.encode())
    return v.decode() if v is not None else default


def number(fields: dict, name: str, default: float = 0.0) -> float:
    v = fields.get(name.encode())
    return float(v) if v not in (None, b"") else default


def maybe(fields: dict, name: str) -> float | None:
    v = fields.get(name.encode())
    return float(v) if v not in (None, b"") else None


MAX_TILE_SIZE = 256  # pixels per tile side: bounds a result's size (grpc_server.MAX_REPORT)


def tile_rect(width: int, height: int, tile_size: int, index: int) -> tuple[int, int, int, int]:
    """(x, y, width, height) of tile index = ty * tiles_x + tx; edge tiles are clipped."""
    tiles_x = -(-width // tile_size)
    tx, ty = index % tiles_x, index // tiles_x
    x, y = tx * tile_size, ty * tile_size
    return x, y, min(tile_size, width - x), min(tile_size, height - y)


@dataclass
class Job:
    id: str
    status: JobStatus
    created_at: float
    width: int
    height: int
    tile_size: int
    seed: int
    scene_id: str
    renders: list[str]
    error_field: str = ""
    error_message: str = ""
    leases: int = 0
    owner: str = ""  # the principal that submitted the job (core/auth.py)
    blobs: list[str] = field(default_factory=list)  # sha256 of every blob the scene uses
    name: str = ""   # the submitter's label (JobCreate.name)

    @property
    def tiles_x(self) -> int:
        return -(-self.width // self.tile_size)

    @property
    def tiles_y(self) -> int:
        return -(-self.height // self.tile_size)

    @property
    def tiles(self) -> int:
        return self.tiles_x * self.tiles_y

    @property
    def final(self) -> bool:
        return self.status in FINAL

    def tile_rect(self, index: int) -> tuple[int, int, int, int]:
        return tile_rect(self.width, self.height, self.tile_size, index)

    def to_redis(self) -> dict:
        """Every field as text (the Lua scripts store them as given)."""
        return {"id": self.id, "status": JobStatus(self.status).value,
                "created_at": repr(self.created_at), "width": str(self.width), "height": str(self.height),
                "tile_size": str(self.tile_size), "tiles": str(self.tiles), "seed": str(self.seed),
                "scene_id": self.scene_id, "renders": json.dumps(self.renders), "error_field": self.error_field,
                "error_message": self.error_message, "leases": str(self.leases), "owner": self.owner,
                "name": self.name}

    @classmethod
    def from_redis(cls, f: dict) -> "Job":
        return cls(text(f, "id"), JobStatus(text(f, "status", "queued")), number(f, "created_at"), int(number(f, "width")),
                   int(number(f, "height")), int(number(f, "tile_size")), int(text(f, "seed", "0")),
                   text(f, "scene_id"), json.loads(text(f, "renders", "[]")), text(f, "error_field"),
                   text(f, "error_message"), int(number(f, "leases")), text(f, "owner"),
                   json.loads(text(f, "blobs", "[]")), text(f, "name"))


@dataclass
class Render:
    job_id: str
    name: str
    index: int             # position in the job's renders, for error paths
    integrator: str        # a field of the Integrator oneof (core/integrators.py)
    config: bytes          # serialized snell.v1.Integrator, defaults filled
    budget_kind: str
    budget_value: float
    cap: int               # largest pass, in sample units
    tiles: int
    status: JobStatus = JobStatus.QUEUED
    enqueued: int = 0
    passes_done: int = 0
    done_in_pass: dict[int, int] = field(default_factory=dict)  # tiles committed per pass in flight
    started_at: float | None = None
    finished_at: float | None = None
    err_sum: float = 0.0   # sum of the tiles' error sums whose estimate is known
    err_unknown: int = 0   # tiles with fewer than 2 samples in some pixel
    pixels: int = 0
    achieved_time_s: float | None = None  # set when the render is done
    achieved_rel_error: float | None = None
    total_units: int | None = None  # a time budget's final sample count, once the plan decides it
    planned: int = 0       # the passes_done the last plan was made for
    photon_maps_built: int = 0  # summed over workers, from the results' RenderStats
    err_sq: float = 0.0    # sum of the squares of the pixels' terms of err_sum (for the interval)
    tail_from: int | None = None  # a time budget's tail (schedule.PASS_SHARE), once the plan decides it
    tail_cap: int | None = None

    @property
    def schedule(self) -> Schedule:
        return Schedule.of(self.cap, self.budget_kind, self.budget_value, self.total_units, self.tail_from,
                           self.tail_cap)

    @property
    def passes_total(self) -> int | None:
        return self.schedule.passes()

    @property
    def rel_error(self) -> float | None:
        if self.err_unknown or not self.pixels:
            return None
        return math.sqrt(max(self.err_sum, 0.0) / self.pixels)

    @property
    def rel_error_interval(self) -> tuple[float, float] | None:
        if self.err_unknown or not self.pixels:
            return None
        _, low, high = interval(self.err_sum, self.err_sq, self.pixels)
        return low, high

    def elapsed(self, now: float) -> float:
        if self.started_at is None:
            return 0.0
        return (self.finished_at or now) - self.started_at

    def progress(self, now: float) -> Progress:
        return Progress(self.passes_done, self.enqueued, self.elapsed(now), self.rel_error)

    def to_redis(self) -> dict:
        """Every field but `config` (bytes) as text (the Lua scripts store them as given)."""
        return {"job_id": self.job_id, "name": self.name, "index": str(self.index), "integrator": self.integrator,
                "budget_kind": self.budget_kind, "budget_value": repr(self.budget_value), "cap": str(self.cap),
                "tiles": str(self.tiles), "status": JobStatus(self.status).value, "enqueued": str(self.enqueued),
                "passes_done": str(self.passes_done), "err_sum": repr(self.err_sum),
                "err_unknown": str(self.err_unknown), "pixels": str(self.pixels)}

    @classmethod
    def from_redis(cls, f: dict) -> "Render":
        done = {}
        for k, v in f.items():
            m = keys.DONE_FIELD.match(k.decode())
            if m:
                done[int(m[1])] = int(v)
        return cls(text(f, "job_id"), text(f, "name"), int(number(f, "index")), text(f, "integrator"),
                   f.get(b"config", b""), text(f, "budget_kind"), number(f, "budget_value"),
                   int(number(f, "cap", 1)), int(number(f, "tiles")), JobStatus(text(f, "status", "queued")),
                   int(number(f, "enqueued")), int(number(f, "passes_done")), done, maybe(f, "started_at"),
                   maybe(f, "finished_at"), number(f, "err_sum"), int(number(f, "err_unknown")),
                   int(number(f, "pixels")), maybe(f, "achieved_time_s"), maybe(f, "achieved_rel_error"),
                   int_or_none(maybe(f, "total_units")), int(number(f, "planned")),
                   int(number(f, "photon_maps_built")), number(f, "err_sq"),
                   int_or_none(maybe(f, "tail_from")), int_or_none(maybe(f, "tail_cap")))


def int_or_none(v: float | bytes | None) -> int | None:
    """A stored count that may be unset: None (absent) or b'' (the lease script's row) is None."""
    return None if v is None or v == b"" else int(float(v))