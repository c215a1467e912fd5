#!/usr/bin/env bash
# Generate the Python protobuf and gRPC modules from proto/ into build/gen/python
# (never committed) and point the venv at them.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${BUILD:-build}/gen/python
mkdir -p "$out"
stamp=$out/.stamp
want=$(cat proto/*.proto | sha256sum | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  .venv/bin/python -m grpc_tools.protoc -Iproto --python_out="$out" --pyi_out="$out" --grpc_python_out="$out" proto/*.proto
  echo "$want" > "$stamp"
fi
site=$(.venv/bin/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
echo "$(pwd)/$out" > "$site/snell_generated.pth"
