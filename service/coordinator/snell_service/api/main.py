"""The /api/v1 routers, one line each."""
from fastapi import APIRouter

from .routes import blobs, events, jobs, params, renders, scenes, workers

api_router = APIRouter()
api_router.include_router(jobs.router)
api_router.include_router(renders.router)
api_router.include_router(events.router)
api_router.include_router(workers.router)
api_router.include_router(blobs.router)
api_router.include_router(params.router)
api_router.include_router(scenes.router)
