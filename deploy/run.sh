#!/usr/bin/env bash
# `make run`: the whole service on loopback. A redis-server (unless REDIS_URL is
# set), the coordinator, one worker per core; then the underwater example is
# submitted with both integrators. Ctrl-C stops exactly the processes started
# here, by PID.
#
# State kept in .snell/ (gitignored) from one run to the next:
# - tokens.json, admin.token, worker.token: made on the first run. The viewer URL
#   printed below carries the admin token in its fragment (#token=...), which
#   browsers never send to a server or write to its logs.
# - redis/: Redis's append-only file. With `appendfsync everysec` Redis fsyncs
#   once a second, so a crash of Redis itself loses nothing (the writes are in
#   the kernel's page cache), and a crash of the machine loses at most the last
#   second or two of writes: a job accepted in that window can be gone, and tiles
#   committed in it are rendered again (results are idempotent).
set -euo pipefail
cd "$(dirname "$0")/.."

BUILD=${BUILD:-build}
PY=.venv/bin/python
WORKER=$BUILD/service/worker/snell-worker
export PYTHONPATH="$PWD/$BUILD/gen/python${PYTHONPATH:+:$PYTHONPATH}"
tmp=$(mktemp -d -t snell-run.XXXXXX)
state=.snell
pids=()

stop_all() {
  trap - EXIT INT TERM
  echo
  echo "run: stopping ${#pids[@]} processes"
  for pid in "${pids[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done
  for pid in "${pids[@]}"; do wait "$pid" 2>/dev/null || true; done
  rm -rf "$tmp"
}
trap stop_all EXIT
trap 'exit 130' INT TERM

# The port asked for if it is free, else any free one.
port() {
  $PY -c 'import socket, sys
s = socket.socket()
try: s.bind(("127.0.0.1", int(sys.argv[1])))
except OSError: s.bind(("127.0.0.1", 0))
print(s.getsockname()[1])' "$1"
}

wait_for() {  # wait_for WHAT PYTHON-EXPRESSION
  for _ in $(seq 300); do
    $PY -c "$2" 2>/dev/null && return 0
    sleep 0.1
  done
  echo "run: $1 did not come up; logs in $tmp" >&2
  exit 1
}

[ -x "$WORKER" ] || { echo "run: $WORKER is missing (make build)" >&2; exit 1; }

# Tokens on the first run: an admin for the viewer and snell-submit, one for the workers.
mkdir -p "$state/redis"
chmod 700 "$state"
if [ ! -s "$state/tokens.json" ] || [ ! -s "$state/admin.token" ] || [ ! -s "$state/worker.token" ]; then
  rm -f "$state/tokens.json"
  (umask 077
   .venv/bin/snell-token create --principal admin --role admin --file "$state/tokens.json" > "$state/admin.token"
   .venv/bin/snell-token create --principal worker --role worker --file "$state/tokens.json" > "$state/worker.token")
  echo "run: made API tokens in $state/ (tokens.json holds only their hashes)"
fi

if [ -z "${REDIS_URL:-}" ]; then
  redis_port=$(port 6379)
  # Only the server goes to the background, so $! is its PID (TOOLCHAIN pitfall 8).
  redis-server --bind 127.0.0.1 --port "$redis_port" --dir "$PWD/$state/redis" --save "" \
    --appendonly yes --appendfsync everysec > "$tmp/redis.log" 2>&1 &
  pids+=($!)
  REDIS_URL=redis://127.0.0.1:$redis_port/0
  wait_for redis "import redis; redis.Redis.from_url('$REDIS_URL').ping()"
fi

http_port=$(port "${SNELL_HTTP_PORT:-8080}")
grpc_port=$(port "${SNELL_GRPC_PORT:-50051}")
url=http://127.0.0.1:$http_port
.venv/bin/snell-coordinator --redis-url "$REDIS_URL" --http-port "$http_port" --grpc-port "$grpc_port" \
  --tokens-file "$state/tokens.json" --log-level warning > "$tmp/coordinator.log" 2>&1 &
pids+=($!)
wait_for coordinator "import httpx; httpx.get('$url/healthz').raise_for_status()"

workers=$(nproc)
# The workers share this machine: half its RAM for their caches, split between them.
budget=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) * 1024 / 2 / workers ))
for i in $(seq "$workers"); do
  "$WORKER" --coordinator "127.0.0.1:$grpc_port" --threads 1 --token-file "$state/worker.token" \
    --memory-budget "$budget" > "$tmp/worker-$i.log" 2>&1 &
  pids+=($!)
done

echo "run: redis $REDIS_URL, coordinator $url (gRPC 127.0.0.1:$grpc_port), $workers workers"
echo "run: logs in $tmp"
.venv/bin/snell-submit renderer/scenes/underwater.json --server "$url" --token-file "$state/admin.token" \
  --render pt:pt:spp=256 --render pm:pm:passes=64
echo "run: viewer $url/#token=$(cat "$state/admin.token")"
echo "run: API docs $url/docs; snell-submit --token-file $state/admin.token. Ctrl-C stops everything."
wait "${pids[@]}"
