"""Job and render records as they sit in Redis hashes, decoded into typed objects."""
import json
import math
from dataclasses import dataclass, field

from .schedule import FIXED, Progress, Schedule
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


@dataclass
class Job:
    id: str
    status: str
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
        """(x, y, width, height) of tile index = ty * tiles_x + tx; edge tiles are clipped."""
        tx, ty = index % self.tiles_x, index // self.tiles_x
        x, y = tx * self.tile_size, ty * self.tile_size
        return x, y, min(self.tile_size, self.width - x), min(self.tile_size, self.height - y)

    def to_redis(self) -> dict:
        return {"id": self.id, "status": self.status, "created_at": repr(self.created_at), "width": self.width,
                "height": self.height, "tile_size": self.tile_size, "seed": self.seed, "scene_id": self.scene_id,
                "renders": json.dumps(self.renders), "error_field": self.error_field,
                "error_message": self.error_message, "leases": self.leases, "owner": self.owner,
                "name": self.name}

    @classmethod
    def from_redis(cls, f: dict) -> "Job":
        return cls(text(f, "id"), text(f, "status"), number(f, "created_at"), int(number(f, "width")),
                   int(number(f, "height")), int(number(f, "tile_size")), int(number(f, "seed")),
                   text(f, "scene_id"), json.loads(text(f, "renders", "[]")), text(f, "error_field"),
                   text(f, "error_message"), int(number(f, "leases")), text(f, "owner"), text(f, "name"))


@dataclass
class Render:
    job_id: str
    name: str
    index: int             # position in the job's renders, for error paths
    integrator: str        # "pt" | "pm"
    config: bytes          # serialized snell.v1.Integrator, defaults filled
    budget_kind: str
    budget_value: float
    cap: int               # largest pass, in sample units
    tiles: int
    status: str = "queued"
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

    @property
    def schedule(self) -> Schedule:
        return Schedule(self.cap, int(self.budget_value) if self.budget_kind in FIXED else self.total_units)

    @property
    def passes_total(self) -> int | None:
        return self.schedule.passes()

    @property
    def rel_error(self) -> float | None:
        if self.err_unknown or not self.pixels:
            return None
        return math.sqrt(max(self.err_sum, 0.0) / self.pixels)

    def elapsed(self, now: float) -> float:
        if self.started_at is None:
            return 0.0
        return (self.finished_at or now) - self.started_at

    def progress(self, now: float) -> Progress:
        return Progress(self.passes_done, self.enqueued, self.elapsed(now), self.rel_error)

    def to_redis(self) -> dict:
        return {"job_id": self.job_id, "name": self.name, "index": self.index, "integrator": self.integrator,
                "config": self.config, "budget_kind": self.budget_kind, "budget_value": repr(self.budget_value),
                "cap": self.cap, "tiles": self.tiles, "status": self.status, "enqueued": self.enqueued,
                "passes_done": self.passes_done, "err_sum": repr(self.err_sum), "err_unknown": self.err_unknown,
                "pixels": self.pixels}

    @classmethod
    def from_redis(cls, f: dict) -> "Render":
        done = {int(k[5:]): int(v) for k, v in f.items() if k.startswith(b"done:")}
        return cls(text(f, "job_id"), text(f, "name"), int(number(f, "index")), text(f, "integrator"),
                   f.get(b"config", b""), text(f, "budget_kind"), number(f, "budget_value"),
                   int(number(f, "cap", 1)), int(number(f, "tiles")), text(f, "status", "queued"),
                   int(number(f, "enqueued")), int(number(f, "passes_done")), done, maybe(f, "started_at"),
                   maybe(f, "finished_at"), number(f, "err_sum"), int(number(f, "err_unknown")),
                   int(number(f, "pixels")), maybe(f, "achieved_time_s"), maybe(f, "achieved_rel_error"),
                   _int_or_none(maybe(f, "total_units")))


def _int_or_none(v: float | None) -> int | None:
    return None if v is None else int(v)
