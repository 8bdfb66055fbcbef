#!/usr/bin/env bash
# Second command of the README (and what CI runs): install what is missing, build everything
# with warnings as errors, run the whole test suite through CTest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
# napari for the plugin's tests, from PyPI into build/napari-venv (kept between runs).
bash scripts/napari-venv.sh build/napari-venv
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DTINVIZ_WARNINGS_AS_ERRORS=ON
cmake --build build -j2
ctest --test-dir build --output-on-failure -j2 "$@"
