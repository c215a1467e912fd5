#!/usr/bin/env bash
# Bench-only dependencies, for `make bench` and never for `make test`: Mitsuba 3,
# matplotlib and flip-evaluator in the project venv, and Debian's libLLVM 19 for
# Mitsuba's llvm_ad_rgb variant (Dr.Jit needs LLVM >= 15; Debian 12's LLVM 15
# fails instruction selection on this CPU's AVX-512, 19 works). Idempotent:
# nothing is installed when everything is there.
set -euo pipefail
cd "$(dirname "$0")/.."

as_root() { if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi; }

if ! dpkg-query -W -f='${Status}' libllvm19 2>/dev/null | grep -q "install ok installed"; then
  echo "bench_setup: installing libllvm19 (Mitsuba llvm_ad_rgb)"
  as_root apt-get update -qq
  as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends libllvm19 \
    || echo "bench_setup: libllvm19 unavailable: Mitsuba will fall back to scalar_rgb"
fi

missing=()
for module in mitsuba:mitsuba matplotlib:matplotlib flip_evaluator:flip-evaluator; do
  .venv/bin/python -c "import ${module%%:*}" 2>/dev/null || missing+=("${module##*:}")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "bench_setup: installing ${missing[*]} into .venv"
  .venv/bin/pip install -q "${missing[@]}" || {
    # flip-evaluator is optional: the harness reports FLIP only when it imports.
    .venv/bin/pip install -q mitsuba matplotlib
  }
fi
