# The service on one Docker host: Redis, one coordinator, scalable workers.
# From the repository root:
#   deploy/secrets.sh                                   # once: deploy/secrets/ (never committed)
#   docker compose -f deploy/compose.yaml up --build --scale worker=4
# Viewer and API: http://HOST:8080/#token=$(cat deploy/secrets/admin.token)
#
# Only the coordinator's HTTP port is published. Redis and the gRPC port live
# on the `backend` network, which is internal (no route off the host). Redis
# keeps an append-only file on the volume redis-data, fsynced every second
# (appendfsync everysec): a crash of Redis loses at most the last second of
# writes, a `docker compose restart redis` nothing (see deploy/k8s/redis.yaml
# for what such a loss costs a job).
# Validated offline against the Compose specification's schema by
# tests/deploy/; not run here (no container engine on the machines this was
# written on, TOOLCHAIN pitfall 9).
name: snell

# The worker's size, written once: its CPU limit is its render threads; its
# --memory-budget, what its scene, mesh and photon-map caches may hold, is half
# its memory limit (the rest is for rendering: scene builds, photon tracing,
# gRPC messages), as deploy/k8s/worker.yaml says and tests/deploy/ checks.
x-worker-cpus: &worker-cpus "2"
x-worker-memory-limit: &worker-memory-limit 4g
x-worker-memory-budget: &worker-memory-budget 2g

secrets:
  redis_password:
    file: ./secrets/redis_password
  tokens:
    file: ./secrets/tokens.json
  worker_token:
    file: ./secrets/worker.token

volumes:
  redis-data: {}

networks:
  backend:
    internal: true
  frontend: {}

services:
  redis:
    image: redis:7.0
    # The password is read from the secret by a shell, so it is in no file of
    # this repository. docker-entrypoint.sh then drops to the redis user. It is
    # the default user's password, not an ACL user's with the default user off:
    # Redis 7 would drop the AOF's transactions on replay (deploy/k8s/redis.yaml).
    # maxmemory below the memory limit, with noeviction: a full Redis refuses
    # writes (the coordinator answers 503) rather than evicting jobs.
    entrypoint:
      - sh
      - -c
      - >-
        exec docker-entrypoint.sh redis-server --appendonly yes --appendfsync everysec --save ""
        --dir /data --maxmemory 3gb --maxmemory-policy noeviction
        --requirepass "$$(cat /run/secrets/redis_password)"
    secrets: [redis_password]
    volumes:
      - redis-data:/data
    networks: [backend]
    # redis-cli exits 0 on an error reply (NOAUTH, LOADING), so look for PONG.
    healthcheck:
      test: ["CMD-SHELL", "REDISCLI_AUTH=\"$$(cat /run/secrets/redis_password)\" redis-cli ping | grep -q PONG"]
      interval: 5s
      start_period: 30s
    stop_grace_period: 30s
    restart: unless-stopped
    deploy:
      resources:
        limits: {cpus: "2", memory: 4g}

  coordinator:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
      target: coordinator
    image: snell-coordinator
    # The Redis URL carries the password from the secret (hex, so URL-safe).
    entrypoint:
      - sh
      - -c
      - >-
        SNELL_REDIS_URL="redis://:$$(cat /run/secrets/redis_password)@redis:6379/0"
        exec snell-coordinator
    environment:
      SNELL_TOKENS_FILE: /run/secrets/tokens
      SNELL_HTTP_HOST: 0.0.0.0
      SNELL_HTTP_PORT: "8080"
      SNELL_GRPC_HOST: 0.0.0.0
      SNELL_GRPC_PORT: "50051"
    secrets: [redis_password, tokens]
    ports:
      - "8080:8080"  # HTTP API and viewer: the one published port (put TLS in front of it)
    networks: [frontend, backend]
    depends_on:
      redis:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c", "import httpx; httpx.get('http://127.0.0.1:8080/healthz').raise_for_status()"]
      interval: 10s
      start_period: 20s
    restart: unless-stopped
    deploy:
      resources:
        limits: {cpus: "2", memory: 2g}

  worker:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
      target: worker
    image: snell-worker
    command: ["--coordinator", "coordinator:50051", "--threads", *worker-cpus, "--memory-budget", *worker-memory-budget,
              "--token-file", "/run/secrets/worker_token", "--grace-s", "20"]
    secrets: [worker_token]
    networks: [backend]
    # Time to finish or hand back the tile in hand on `docker compose stop`.
    stop_grace_period: 30s
    depends_on:
      - coordinator
    restart: unless-stopped
    deploy:
      replicas: 2
      resources:
        limits: {cpus: *worker-cpus, memory: *worker-memory-limit}
