"""Every integrator's parameters (from the proto rule options) and the presets."""
from typing import Any

from fastapi import APIRouter

from ...job_request import PARAMS, UNIT
from ...presets import PRESETS
from ...integrators import describe
from ...schemas import ParamsPublic

router = APIRouter(prefix="/params", tags=["params"])


@router.get("", response_model=ParamsPublic)
async def list_params() -> Any:
    """Parameters with type, default, bounds and doc; presets with their budgets and params."""
    integrators = [{"name": name, "budget": UNIT[name], "params": describe(cls)} for name, cls in PARAMS.items()]
    return {"integrators": integrators, "presets": PRESETS}
