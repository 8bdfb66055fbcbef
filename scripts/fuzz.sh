#!/usr/bin/env bash
# Builds the libFuzzer targets of fuzz/ in build-fuzz/ (clang, ASan + UBSan) and runs each for
# a bounded time: scripts/fuzz.sh [SECONDS_PER_TARGET] (default 60). Exits non-zero if any
# target crashed, leaked, hung past -timeout or went past the RSS limit; the input that did it
# is left in build-fuzz/artifacts/ (reproduce: build-fuzz/fuzz/<target> <artifact>).
# FUZZ_TARGETS="fuzz_scene fuzz_camera_path" runs only those.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-60}"

cmake -S . -B build-fuzz -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DTINVIZ_FUZZ=ON -DTINVIZ_BUILD_TESTS=OFF >/dev/null
targets=(${FUZZ_TARGETS:-fuzz_stack_loader fuzz_scene fuzz_camera_path fuzz_scene_patch fuzz_zarr_store})
cmake --build build-fuzz -j2 --target "${targets[@]}"

export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
mkdir -p build-fuzz/artifacts
failed=()
for target in "${targets[@]}"; do
  name="${target#fuzz_}"
  # New inputs the fuzzer finds go to the first folder (build-fuzz/corpus, kept between runs
  # so that a longer run continues where the last stopped); the committed seeds are only read.
  mkdir -p "build-fuzz/corpus/$name"
  dict=()
  if [ "$name" != stack_loader ]; then dict=(-dict=fuzz/json.dict); fi
  echo "fuzz.sh: $target for ${seconds}s"
  if ! "build-fuzz/fuzz/$target" -max_total_time="$seconds" -rss_limit_mb=2048 -timeout=10 \
      -print_final_stats=1 "${dict[@]}" -artifact_prefix="build-fuzz/artifacts/$name-" \
      "build-fuzz/corpus/$name" "fuzz/corpus/$name" 2>"build-fuzz/$name.log"; then
    failed+=("$target")
    tail -n 60 "build-fuzz/$name.log"
  fi
  grep -E '^(stat::number_of_executed_units|stat::peak_rss_mb)|^Done' "build-fuzz/$name.log" || true
done

if [ ${#failed[@]} -ne 0 ]; then
  echo "fuzz.sh: FAILED: ${failed[*]} (inputs in build-fuzz/artifacts/, logs in build-fuzz/*.log)"
  exit 1
fi
echo "fuzz.sh: all ${#targets[@]} targets ran ${seconds}s without a finding"
