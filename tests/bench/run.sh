#!/usr/bin/env bash
# `make bench`: install the bench-only dependencies, then run every part of the
# benchmark (tests/bench/README.md) into tests/bench/results/: about 17 min on
# 2 cores with the references cached by scene hash, about 35 min the first time.
# Extra arguments go to the harness, e.g. tests/bench/run.sh --parts throughput
set -euo pipefail
cd "$(dirname "$0")/../.."
deploy/bench_setup.sh
export BUILD=${BUILD:-build}
ninja -C "$BUILD" snell-bench > /dev/null
cd tests/bench
exec ../../.venv/bin/python -m harness.bench --build "../../$BUILD" "$@"
