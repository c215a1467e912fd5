"""The one error type for bad input: a field path relative to the request body, a
message and the HTTP status it maps to. The API turns it into
{"detail": {"field": ..., "message": ...}}."""


class InputError(Exception):
    def __init__(self, field: str, message: str, status_code: int = 422):
        super().__init__(f"{field}: {message}" if field else message)
        self.field = field
        self.message = message
        self.status_code = status_code

    def __reduce__(self):  # so that it survives the trip back from a parsing process
        return type(self), (self.field, self.message, self.status_code)


def join(path: str, name: str) -> str:
    """Field path of `name` inside `path`: "scene" + "shapes" -> "scene.shapes"."""
    return f"{path}.{name}" if path else name
