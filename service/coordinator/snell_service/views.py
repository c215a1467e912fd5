"""Job and render records as the API shows them (JobPublic, RenderPublic)."""
import time

from .core.integrators import UNITS, info
from .job_request import params_public
from .proto import scene_pb2
from .queue.estimate import error_kind
from .queue.records import Job, Render


def job_public(job: Job, renders: list[Render], now: float | None = None) -> dict:
    now = time.time() if now is None else now
    error = {"field": job.error_field, "message": job.error_message} if job.status == "failed" else None
    return {"id": job.id, "name": job.name, "owner": job.owner, "status": job.status, "error": error, "created_at": job.created_at,
            "width": job.width, "height": job.height, "tile_size": job.tile_size, "tiles_x": job.tiles_x,
            "tiles_y": job.tiles_y, "seed": job.seed, "renders": [render_public(r, now) for r in renders]}


def render_public(r: Render, now: float) -> dict:
    budget_value = int(r.budget_value) if r.budget_kind in UNITS else r.budget_value
    total = r.passes_total
    current = r.done_in_pass.get(r.passes_done, 0) if total is None or r.passes_done < total else 0
    achieved = None
    band = r.rel_error_interval
    band = list(band) if band is not None else None
    if r.achieved_time_s is not None:
        achieved = {"time_s": r.achieved_time_s, "rel_error": r.achieved_rel_error,
                    "rel_error_interval": band if r.achieved_rel_error is not None else None}
    return {"name": r.name, "integrator": r.integrator,
            "params": params_public(scene_pb2.Integrator.FromString(r.config)),
            "budget": {r.budget_kind: budget_value}, "status": r.status, "passes_total": total,
            "passes_done": r.passes_done, "tiles_per_pass": r.tiles, "tiles_done_current_pass": current,
            "samples": r.schedule.units_after(r.passes_done), "elapsed_s": r.elapsed(now),
            "rel_error": r.rel_error, "rel_error_interval": band, "error_kind": error_kind(r.integrator),
            "achieved": achieved, "photon_maps_built": r.photon_maps_built,
            "photon_maps_per_pass": r.photon_maps_built / r.passes_done
            if info(r.integrator).pass_major and r.passes_done else None}
