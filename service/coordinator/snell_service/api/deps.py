"""Dependencies of the route handlers (Annotated aliases): settings, Redis clients,
the calling principal, and the job it may see."""
from typing import Annotated

from fastapi import Depends, Path, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from redis.asyncio import Redis

from ..core.auth import ANONYMOUS, Principal, Role
from ..core.config import Settings
from ..errors import InputError
from ..limits import check_rate
from ..offload import Offload
from ..queue.records import Job
from ..queue.store import load_job


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_redis(request: Request) -> Redis:
    return request.app.state.redis_http


def get_blocking_redis(request: Request) -> Redis:
    return request.app.state.redis_blocking


def get_offload(request: Request) -> Offload:
    return request.app.state.offload


SettingsDep = Annotated[Settings, Depends(get_settings)]
RedisDep = Annotated[Redis, Depends(get_redis)]
BlockingRedisDep = Annotated[Redis, Depends(get_blocking_redis)]
OffloadDep = Annotated[Offload, Depends(get_offload)]

# Tokens come from the Authorization header only, never from the URL (which
# access logs and browser histories keep).
bearer_scheme = HTTPBearer(auto_error=False, description="an API token: `snell-token create --role user ...`")


async def get_principal(request: Request, r: RedisDep, settings: SettingsDep,
                        credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer_scheme)]
                        ) -> Principal:
    """Who calls (401 without a valid token), within its request rate (429)."""
    tokens = request.app.state.tokens.current()
    if not tokens.configured:
        principal = ANONYMOUS  # no tokens at all: allowed only on loopback or with --insecure (main.py)
    else:
        if credentials is None:
            raise InputError("Authorization", "an API token is required: send `Authorization: Bearer <token>`", 401)
        principal = tokens.verify(credentials.credentials)
        if principal is None:
            raise InputError("Authorization", "the token is not valid (unknown, or revoked)", 401)
        if principal.role is Role.WORKER:
            raise InputError("Authorization", "a worker token may call the TileQueue gRPC service only", 403)
    await check_rate(r, settings, principal.name)
    return principal


PrincipalDep = Annotated[Principal, Depends(get_principal)]


async def require_admin(principal: PrincipalDep) -> Principal:
    if not principal.is_admin:
        raise InputError("Authorization", f"{principal.name} is not an admin", 403)
    return principal


AdminDep = Annotated[Principal, Depends(require_admin)]


def may_see(principal: Principal, job: Job) -> bool:
    return principal.is_admin or job.owner == principal.name


async def get_job(r: RedisDep, principal: PrincipalDep,
                  job_id: Annotated[str, Path(pattern=r"^[0-9a-f]{1,64}$")]) -> Job:
    """The job, if the caller may see it: another principal's job is as good as absent (404)."""
    job = await load_job(r, job_id)
    if job is None or not may_see(principal, job):
        raise InputError("job_id", f"job {job_id} not found", 404)
    return job


JobDep = Annotated[Job, Depends(get_job)]


def render_name(job: Job, name: str) -> str:
    if name not in job.renders:
        raise InputError("name", f"job {job.id} has no render {name!r}", 404)
    return name
