#!/usr/bin/env bash
# The secrets of a deployment, made once: the Redis password, an admin API
# token, the worker token, and the coordinators' tokens file (their SHA-256
# hashes only, core/auth.py).
#
#   deploy/secrets.sh [DIR]         files in DIR (default deploy/secrets), which
#                                   deploy/compose.yaml mounts as Compose secrets
#   deploy/secrets.sh --k8s [DIR]   the same files, then the Kubernetes Secrets
#                                   snell-redis, snell-coordinator and snell-worker
#                                   on stdout: deploy/secrets.sh --k8s | kubectl apply -f -
#
# Files that exist are kept, so a second run changes nothing. No token is
# printed: the admin token is in DIR/admin.token (open the viewer at
# http://HOST:8080/#token=<it>); more users: snell-token create --file DIR/tokens.json
# (then update the Secret, or restart the compose coordinator).
set -euo pipefail
cd "$(dirname "$0")/.."

k8s=false
if [ "${1:-}" = "--k8s" ]; then k8s=true; shift; fi
dir=${1:-deploy/secrets}
PY=${PYTHON:-.venv/bin/python}  # with snell_service installed (make build)

umask 077
mkdir -p "$dir"
[ -f "$dir/.gitignore" ] || echo '*' > "$dir/.gitignore"  # never committed
[ -s "$dir/redis_password" ] || "$PY" -c 'import secrets; print(secrets.token_hex(32))' > "$dir/redis_password"
if [ ! -s "$dir/tokens.json" ]; then
  "$PY" -m snell_service.tokens create --principal admin --role admin --file "$dir/tokens.json" > "$dir/admin.token"
  "$PY" -m snell_service.tokens create --principal worker --role worker --file "$dir/tokens.json" > "$dir/worker.token"
fi
# Compose bind-mounts secret files with their own modes, and the containers run
# as non-root users: the mounted files are world-readable inside a directory
# only its owner can enter.
chmod 0700 "$dir"
chmod 0644 "$dir/redis_password" "$dir/tokens.json" "$dir/worker.token"
echo "secrets: in $dir (admin token: $dir/admin.token)" >&2

$k8s || exit 0
# One JSON document per Secret (JSON is YAML), so no YAML emitter is needed.
"$PY" - "$dir" <<'EOF'
import json, sys
from pathlib import Path

d = Path(sys.argv[1])
first_line = lambda name: (d / name).read_text().splitlines()[0]
secrets = {
    "snell-redis": {"password": first_line("redis_password")},
    "snell-coordinator": {"tokens.json": (d / "tokens.json").read_text()},
    "snell-worker": {"token": first_line("worker.token")},
}
for name, data in secrets.items():
    print("---")
    print(json.dumps({"apiVersion": "v1", "kind": "Secret", "type": "Opaque",
                      "metadata": {"name": name, "labels": {"app": "snell"}}, "stringData": data}, indent=2))
EOF
