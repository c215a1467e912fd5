#!/usr/bin/env bash
# Build the fuzz targets (clang-14, libFuzzer, ASan, UBSan) into $BUILD/fuzz and
# run each for FUZZ_SECONDS (default 20) from the seed corpora kept in the repo;
# `make test` runs this. Inputs the fuzzer finds are kept in $BUILD/fuzz/corpus
# between runs; a crash leaves its input in $BUILD/fuzz/artifacts and fails.
# Add a fixed crash's input to tests/fuzz/regressions/<target>/ so it stays a seed.
set -euo pipefail
cd "$(dirname "$0")/../.."
out=${BUILD:-build}/fuzz
seconds=${FUZZ_SECONDS:-20}
jobs=${JOBS:-$(nproc)}

launcher=()
command -v ccache >/dev/null && launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
cmake -S tests/fuzz -B "$out" -G Ninja -DCMAKE_CXX_COMPILER=clang++-14 -DCMAKE_BUILD_TYPE=None "${launcher[@]}" >/dev/null
cmake --build "$out" -j "$jobs" | grep -v '^\[' || true
cmake --build "$out" -j "$jobs" >/dev/null  # fails here if the build did

declare -A seeds=(
  [fuzz_scene]="tests/data/bad_scenes renderer/scenes"
  [fuzz_mesh_obj]="tests/data/meshes renderer/scenes/meshes tests/data/bad_scenes/corrupt.obj"
  [fuzz_mesh_ply]="tests/data/meshes"
  [fuzz_mesh_glb]="tests/data/meshes"
)
declare -A max_len=([fuzz_scene]=16384 [fuzz_mesh_obj]=65536 [fuzz_mesh_ply]=65536 [fuzz_mesh_glb]=65536)

# An input that runs past the timeout fails the run: the limits keep every
# input well under a second, and the margin is for a machine shared with others.
timeout=30

# Leaks inside Debian's Assimp are the library's (lsan.supp says which); ours still fail.
export LSAN_OPTIONS="suppressions=$PWD/tests/fuzz/lsan.supp${LSAN_OPTIONS:+:$LSAN_OPTIONS}"

run() {
  local target=$1 corpus=$out/corpus/$1 dirs=()
  mkdir -p "$corpus" "$out/artifacts"
  [ -d "tests/fuzz/regressions/$target" ] && dirs+=("tests/fuzz/regressions/$target")
  # libFuzzer takes directories; a single seed file is copied into the work corpus.
  for s in ${seeds[$target]}; do
    if [ -d "$s" ]; then dirs+=("$s"); else cp "$s" "$corpus/"; fi
  done
  if "$out/$target" "$corpus" "${dirs[@]}" -max_total_time="$seconds" -timeout=$timeout -rss_limit_mb=2048 \
      -max_len="${max_len[$target]}" -artifact_prefix="$out/artifacts/$target-" -print_final_stats=1 \
      > "$out/$target.log" 2>&1; then
    echo "fuzz: $target ok, $(grep -o 'stat::number_of_executed_units: *[0-9]*' "$out/$target.log" | grep -o '[0-9]*$') inputs in ${seconds}s"
  else
    echo "fuzz: $target FAILED; see $out/$target.log"; tail -40 "$out/$target.log"; return 1
  fi
}

status=0
targets=(fuzz_scene fuzz_mesh_obj fuzz_mesh_ply fuzz_mesh_glb)
for ((i = 0; i < ${#targets[@]}; i += jobs)); do
  pids=()
  for t in "${targets[@]:i:jobs}"; do run "$t" & pids+=($!); done
  for p in "${pids[@]}"; do wait "$p" || status=1; done
done
exit $status
