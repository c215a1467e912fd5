# The service on one Docker host: Redis, one coordinator, scalable workers.
# NOT TESTED here: the machine this was written on has no Docker engine
# (TOOLCHAIN pitfall 9). Usage, from the repository root:
#   docker compose -f deploy/compose.yaml up --build --scale worker=4
# Viewer and API: http://localhost:8080 (API docs at /docs).
#
# Workers on other machines join by pointing at this host's gRPC port:
#   snell-worker --coordinator THIS_HOST:50051 --threads N
# (or the worker image: docker run snell-worker --coordinator THIS_HOST:50051).
# The gRPC port has no authentication or TLS: expose it on a trusted network only.
name: snell

services:
  redis:
    image: redis:7.0
    # Tile accumulators live here; without persistence a Redis restart loses the jobs.
    command: ["redis-server", "--save", "", "--appendonly", "no"]
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s

  coordinator:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
      target: coordinator
    image: snell-coordinator
    environment:
      SNELL_REDIS_URL: redis://redis:6379/0
    ports:
      - "8080:8080"    # HTTP API and viewer
      - "50051:50051"  # TileQueue gRPC, for workers
    depends_on:
      redis:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c", "import httpx; httpx.get('http://127.0.0.1:8080/healthz').raise_for_status()"]
      interval: 10s

  worker:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
      target: worker
    image: snell-worker
    command: ["--coordinator", "coordinator:50051"]
    # Time to finish or hand back the tile in hand on `docker compose stop`.
    stop_grace_period: 30s
    depends_on:
      - coordinator
    deploy:
      replicas: 2
