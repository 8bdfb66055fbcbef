#!/usr/bin/env bash
# Regenerates the TIFF seeds in fuzz/corpus/stack_loader/ (committed; the JSON seeds beside
# them are written by hand). Builds the plain make_fuzz_seeds program in build-fuzz/.
set -euo pipefail
cd "$(dirname "$0")/.."
cmake -S . -B build-fuzz -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DTINVIZ_FUZZ=ON -DTINVIZ_BUILD_TESTS=OFF >/dev/null
cmake --build build-fuzz -j2 --target make_fuzz_seeds
build-fuzz/fuzz/make_fuzz_seeds fuzz/corpus/stack_loader
ls -l fuzz/corpus/stack_loader
