"""The /api/v1 routers, one line each. Every one of them needs a token (api/deps.py)."""
from fastapi import APIRouter, Depends

from ..schemas import ErrorPublic
from .deps import get_principal
from .routes import blobs, events, jobs, params, renders, scenes, workers

# What any route may answer besides its own: bad input, no or a wrong token, a
# role that may not, a limit reached (Retry-After), Redis unavailable (Retry-After).
COMMON = {status: {"model": ErrorPublic, "description": why} for status, why in (
    (401, "no token, or not a valid one"), (403, "the token's role may not do this, or the request was refused "
                                              "(cross-origin, no X-Snell-Request)"),
    (415, "not JSON or multipart"), (422, "bad input: `field` names the path"),
    (429, "a rate limit or quota is reached: see Retry-After"),
    (503, "the job store is unavailable: see Retry-After"))}
api_router = APIRouter(dependencies=[Depends(get_principal)], responses=COMMON)
api_router.include_router(jobs.router)
api_router.include_router(renders.router)
api_router.include_router(events.router)
api_router.include_router(workers.router)
api_router.include_router(blobs.router)
api_router.include_router(params.router)
api_router.include_router(scenes.router)
