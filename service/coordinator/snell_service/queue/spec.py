"""A checked job as the queue stores it (job_request.py builds it from a request)."""
from dataclasses import dataclass, field

from ..proto import scene_pb2


@dataclass
class RenderSpec:
    name: str
    integrator: str
    config: scene_pb2.Integrator  # parameters with every default filled
    budget_kind: str              # spp | passes | time_budget_s | target_rel_error
    budget_value: float


@dataclass
class JobSpec:
    scene: scene_pb2.Scene
    width: int
    height: int
    tile_size: int
    seed: int
    renders: list[RenderSpec]
    blobs: dict[str, bytes] = field(default_factory=dict)     # uploads to store, by sha256
    blob_refs: list[tuple[str, str]] = field(default_factory=list)  # (field path, sha256) to exist
    name: str = ""                                                   # the job's label (JobCreate.name)
