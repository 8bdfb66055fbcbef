#!/usr/bin/env bash
# Installs the Debian 12 packages tinviz needs to build, run and test.
# Idempotent: packages already present are skipped, and apt is not touched at all when
# nothing is missing (so the second run costs a few milliseconds).
set -euo pipefail

packages=(
  build-essential cmake pkg-config
  # clang with libFuzzer and the sanitizer runtimes (scripts/fuzz.sh), llvm-symbolizer for
  # readable sanitizer stacks (scripts/test-sanitized.sh, scripts/fuzz.sh)
  clang libclang-rt-14-dev llvm-14
  pocl-opencl-icd ocl-icd-opencl-dev opencl-c-headers opencl-clhpp-headers clinfo
  libopenimageio-dev openimageio-tools
  libtiff-dev libpugixml-dev libpng-dev libfreetype-dev fonts-dejavu-core
  # OME-Zarr chunks: blosc (with its lz4/zstd/zlib inner codecs), zstd, zlib
  libblosc-dev libzstd-dev zlib1g-dev
  libcli11-dev nlohmann-json3-dev libfmt-dev libspdlog-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libcpp-httplib-dev
  chromium chromium-driver python3-selenium
  # the Python module (python/) and its tests: pybind11 and Debian's Python 3.11 with numpy,
  # tifffile and Pillow (what the tests write and read stacks and images with)
  pybind11-dev python3-dev python3-numpy python3-pytest python3-tifffile python3-pil python3-venv
  # the OME-Zarr tests (tests/python/test_zarr.py, the browser test's store) write their stores
  # with zarr 2.13
  python3-zarr python3-numcodecs
  # napari's tests (tests/napari/, napari itself from PyPI: scripts/napari-venv.sh): a virtual X
  # server with Mesa's OpenGL, and what the Qt of PyQt5's wheel loads for its xcb platform
  xvfb xauth libgl1-mesa-dri libegl1 libfontconfig1 libdbus-1-3 libxkbcommon-x11-0
  libxcb-icccm4 libxcb-image0 libxcb-keysyms1 libxcb-randr0 libxcb-render-util0 libxcb-shape0
  libxcb-xfixes0 libxcb-xinerama0 libxcb-xkb1 libxcb-util1
  ffmpeg
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed'; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi

echo "install-deps: installing ${missing[*]}"
sudo_cmd=()
if [ "$(id -u)" -ne 0 ]; then sudo_cmd=(sudo); fi
export DEBIAN_FRONTEND=noninteractive
"${sudo_cmd[@]}" apt-get update -qq
"${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
