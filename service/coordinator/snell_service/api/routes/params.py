"""Every integrator's parameters (from the proto rule options) and the presets."""
from typing import Any

from fastapi import APIRouter

from ...core import integrators
from ...presets import PRESETS
from ...schemas import ParamsPublic

router = APIRouter(prefix="/params", tags=["params"])


@router.get("", response_model=ParamsPublic)
async def list_params() -> Any:
    """Parameters with type, default, bounds and doc; presets with their budgets and params."""
    return {"integrators": integrators.public(), "presets": PRESETS}
