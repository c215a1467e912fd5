"""The workers seen recently."""
from typing import Any

from fastapi import APIRouter

from ...queue import workers
from ...schemas import WorkersPublic
from ..deps import AdminDep, RedisDep, SettingsDep

router = APIRouter(prefix="/workers", tags=["workers"])


@router.get("", response_model=WorkersPublic)
async def list_workers(*, r: RedisDep, settings: SettingsDep, _admin: AdminDep) -> Any:
    """Each worker's last heartbeat, tiles done, throughput and state (admins only)."""
    return {"workers": await workers.list_workers(r, settings.lease_timeout_s)}
