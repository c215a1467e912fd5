"""The generated protobuf and gRPC modules (deploy/gen_python.sh writes them into
$BUILD/gen/python and puts that directory on the venv's path)."""
try:
    import queue_pb2  # noqa: F401  (re-exported)
    import queue_pb2_grpc  # noqa: F401
    import scene_pb2  # noqa: F401
except ImportError as e:  # pragma: no cover - only without a build
    raise ImportError(f"{e}: the generated proto modules are missing; run `make build`") from e
