"""The job submission body is read by hand (JSON or multipart), so its schema is
added to the OpenAPI document explicitly."""
from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

from ..schemas import JobCreate


def add_job_schema(app: FastAPI) -> None:
    def openapi() -> dict:
        if app.openapi_schema is None:
            schema = get_openapi(title=app.title, version=app.version, summary=app.summary, routes=app.routes)
            job = JobCreate.model_json_schema(ref_template="#/components/schemas/{model}")
            components = schema.setdefault("components", {}).setdefault("schemas", {})
            components.update(job.pop("$defs", {}))
            components["JobCreate"] = job
            app.openapi_schema = schema
        return app.openapi_schema
    app.openapi = openapi
