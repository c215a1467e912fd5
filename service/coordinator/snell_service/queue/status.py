"""The status of a job or a render, defined once. The API schema exports it
(JobPublic.status is this enum), and the viewer reads it from there."""
import enum


class JobStatus(str, enum.Enum):
    QUEUED = "queued"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"
    CANCELLED = "cancelled"

    @property
    def final(self) -> bool:
        return self in FINAL

    @classmethod
    def __get_pydantic_json_schema__(cls, core_schema, handler):
        """The schema names the final statuses too (`x-final`), so clients need not."""
        schema = handler.resolve_ref_schema(handler(core_schema))
        schema["x-final"] = [s.value for s in cls if s.final]
        return schema


FINAL = frozenset({JobStatus.DONE, JobStatus.FAILED, JobStatus.CANCELLED})
