#!/usr/bin/env bash
# First command of the README: install what is missing, build, render the built-in demo.
# Output: demo-out/channel-{0,1,2}.png, combined.png, mosaic.png.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j2 --target tinviz
./build/tinviz render --demo -o demo-out "$@"
echo "demo images are in $(pwd)/demo-out (open mosaic.png first)"
