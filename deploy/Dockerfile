# Images for deploy/compose.yaml and deploy/k8s: `worker` and `coordinator`.
# NOT BUILT on the machines this was written on (no Docker engine there);
# tests/deploy/ checks what can be checked offline: the stages the manifests
# name exist and every COPY source is in the repository. The package names are
# those deploy/setup.sh installs on Debian 12. Dockerfile.dockerignore keeps
# build trees, the venv and deploy/secrets/ out of the build context.
# Build from the repository root:
#   docker build -f deploy/Dockerfile --target worker -t snell-worker .
#   docker build -f deploy/Dockerfile --target coordinator -t snell-coordinator .

FROM debian:12 AS build
RUN apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      g++ cmake ninja-build pkg-config libembree-dev libtbb-dev libopenimageio-dev \
      libgrpc++-dev libprotobuf-dev protobuf-compiler protobuf-compiler-grpc libssl-dev \
      libgtest-dev nlohmann-json3-dev libassimp-dev libcli11-dev libnanoflann-dev \
      pybind11-dev python3-dev python3-venv \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
# SNELL_NATIVE=OFF: the image must run on CPUs other than the build host's.
RUN cmake -S . -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release -DSNELL_BUILD_TESTS=OFF -DSNELL_NATIVE=OFF \
    && cmake --build /build --target snell-worker snell snell_renderer_python

# The worker runs in the build image: it has every shared library the binary needs.
# It runs as an unprivileged user (uid 10001, as the manifests' securityContext says).
FROM build AS worker
RUN cp /build/service/worker/snell-worker /build/renderer/snell /usr/local/bin/ \
    && useradd --system --uid 10001 --no-create-home snell
USER 10001
# SIGTERM: finish the tile in hand (or hand it back after --grace-s), then exit 0.
STOPSIGNAL SIGTERM
ENTRYPOINT ["snell-worker"]
CMD ["--coordinator", "coordinator:50051"]

# The coordinator validates scenes and inspects meshes with the renderer's own
# parser (the snell_renderer module), so it runs on the build image too: the
# module was built there for Debian 12's Python 3.11 and links its libraries.
FROM build AS coordinator
WORKDIR /srv/snell
RUN python3 -m venv /opt/venv
ENV PATH=/opt/venv/bin:$PATH
COPY deploy/requirements.txt deploy/requirements.txt
RUN pip install --no-cache-dir -r deploy/requirements.txt
COPY proto proto
COPY service/coordinator service/coordinator
COPY renderer/scenes renderer/scenes
COPY web web
RUN mkdir -p gen && python -m grpc_tools.protoc -Iproto --python_out=gen --grpc_python_out=gen proto/*.proto \
    && cp /build/gen/python/snell_renderer*.so gen/ \
    && pip install --no-cache-dir --no-deps -e service/coordinator
ENV PYTHONPATH=/srv/snell/gen \
    SNELL_HTTP_HOST=0.0.0.0 \
    SNELL_GRPC_HOST=0.0.0.0 \
    SNELL_WEB_DIR=/srv/snell/web \
    SNELL_SCENES_DIR=/srv/snell/renderer/scenes
RUN useradd --system --uid 10001 --no-create-home snell
USER 10001
EXPOSE 8080 50051
HEALTHCHECK CMD ["python", "-c", "import httpx; httpx.get('http://127.0.0.1:8080/healthz').raise_for_status()"]
ENTRYPOINT ["snell-coordinator"]
