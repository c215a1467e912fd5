"""Request and response shapes of the HTTP API (what the OpenAPI document shows)."""
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, create_model

from .core.integrators import INTEGRATORS, NAMES, UNITS
from .queue.records import MAX_TILE_SIZE
from .queue.status import JobStatus

Integrator = Literal[NAMES]  # the fields of scene.proto's Integrator oneof
Preset = Literal["draft", "preview", "final"]


class _RenderName(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    name: str = Field(pattern=r"^[A-Za-z0-9_.-]{1,32}$")
    integrator: Integrator


def _unit_field(unit: str):
    users = ", ".join(i.name for i in INTEGRATORS.values() if i.unit == unit)
    return int | None, Field(None, ge=1, description=f"budget in {unit} ({users})")


# A budget field per integrator unit (scene.proto's IntegratorFacts.unit).
RenderCreate = create_model(
    "RenderCreate", __base__=_RenderName,
    __doc__="""One render of the job's scene. Exactly one budget: its integrator's unit
    (spp, passes: see /api/v1/params), time_budget_s, or target_rel_error; or a preset that supplies it.""",
    **{unit: _unit_field(unit) for unit in UNITS},
    time_budget_s=(float | None, Field(None, gt=0, allow_inf_nan=False, description="render for this long")),
    target_rel_error=(float | None, Field(None, gt=0, allow_inf_nan=False,
                                          description="render until the estimated relative error is below this")),
    preset=(Preset | None, None),
    params=(dict[str, Any], Field(default_factory=dict, description="integrator parameters, see /api/v1/params")))


EXAMPLE_JOB = {"scene": {"camera": {"width": 32, "height": 32},
                         "shapes": [{"sphere": {"radius": 1}, "emission": {"radiance": [1, 1, 1]}}]},
               "renders": [{"name": "pt", "integrator": "pt", "spp": 4}]}


class JobCreate(BaseModel):
    """A scene and the renders to make of it. Over multipart, this is the `job` part."""
    model_config = ConfigDict(extra="forbid", strict=True, json_schema_extra={"examples": [EXAMPLE_JOB]})
    scene: dict[str, Any] | str = Field(description="snell.v1.Scene as JSON (object, or its text)")
    renders: list[RenderCreate] = Field(min_length=1)
    # 64: at 32 and below the fixed per-task cost (lease, report, merge: 5-7 ms)
    # is over 5% of a task's render time (tests/bench/results/summary.md).
    tile_size: int = Field(64, ge=8, le=MAX_TILE_SIZE)
    seed: int = Field(0, ge=0, le=2**64 - 1)
    name: str = Field("", max_length=64, description="a label for job lists, such as the scene's file name")


class ErrorDetail(BaseModel):
    field: str
    message: str


class ErrorPublic(BaseModel):
    detail: ErrorDetail


class Achieved(BaseModel):
    time_s: float
    rel_error: float | None
    rel_error_interval: list[float] | None = Field(
        None, description="95% confidence interval [low, high] of rel_error (queue/estimate.py)")


class RenderPublic(BaseModel):
    name: str
    integrator: Integrator
    params: dict[str, Any]
    budget: dict[str, float | int]
    status: JobStatus
    passes_total: int | None
    passes_done: int
    tiles_per_pass: int
    tiles_done_current_pass: int
    samples: int
    elapsed_s: float
    rel_error: float | None = Field(description="estimated relative error sqrt(relMSE), from the spread of "
                                                "independent replicas (queue/estimate.py)")
    rel_error_interval: list[float] | None = Field(None, description="its 95% confidence interval [low, high]")
    error_kind: str = Field("variance", description="'variance' for an unbiased integrator (the estimate is the "
                                                    "whole error); 'variance only' when the integrator is biased "
                                                    "(pm) and the bias is not in the estimate")
    achieved: Achieved | None
    photon_maps_built: int = Field(description="photon maps built for this render, summed over workers (pm)")
    photon_maps_per_pass: float | None = Field(
        description="photon_maps_built over the passes done (pm; 1 when each map was built once)")


class JobPublic(BaseModel):
    id: str
    name: str
    owner: str
    status: JobStatus
    error: ErrorDetail | None
    created_at: float
    width: int
    height: int
    tile_size: int
    tiles_x: int
    tiles_y: int
    seed: int
    renders: list[RenderPublic]


class JobsPublic(BaseModel):
    jobs: list[JobPublic]


class HistoryPoint(BaseModel):
    elapsed_s: float
    rel_error: float | None
    samples: int


class HistoryPublic(BaseModel):
    points: list[HistoryPoint]


class WorkerPublic(BaseModel):
    worker_id: str
    host: str
    threads: int
    last_heartbeat_s_ago: float
    tiles_done: int
    samples_per_s: float
    state: Literal["rendering", "idle", "lost"]
    memory_budget_bytes: int = Field(description="what the worker's caches may hold (0: not reported)")
    rss_bytes: int = Field(description="the worker's resident set size at its last call")


class WorkersPublic(BaseModel):
    workers: list[WorkerPublic]


class BlobPublic(BaseModel):
    sha256: str
    size: int


class ParamPublic(BaseModel):
    name: str
    type: str
    default: Any
    min: float | None
    gt: float | None
    max: float | None
    doc: str


class IntegratorPublic(BaseModel):
    name: Integrator
    summary: str
    budget: Literal[UNITS] = Field(description="the unit a budget counts, and the render field that gives it")
    pass_major: bool = Field(description="each pass builds a map its tiles share; a pass is one unit")
    min_units_for_target: int = Field(description="a target_rel_error is trusted only after this many units")
    params: list[ParamPublic]


class ParamsPublic(BaseModel):
    integrators: list[IntegratorPublic]
    presets: dict[str, dict[str, dict]]


class ExampleScenePublic(BaseModel):
    name: str
    url: str


class ExampleScenesPublic(BaseModel):
    scenes: list[ExampleScenePublic]
