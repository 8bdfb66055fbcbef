#!/usr/bin/env bash
# The napari test environment (tests/napari/): napari, its Qt, napari-animation and pytest-qt
# from PyPI in a venv
# (default build/napari-venv), on Debian's /usr/bin/python3, the interpreter the module is built
# for. Made once and kept; made again only when the pins below change (~4 min, ~900 MB).
#
# numpy stays below 2: the module is built with Debian's pybind11 2.10, which predates numpy 2's
# changed C structures (pybind11 2.12 is the first to support them).
set -euo pipefail
venv="${1:-build/napari-venv}"
pins=(napari==0.9.2 pyqt5==5.15.11 npe2==0.10.0 napari-animation==0.0.10 pytest==9.2.0 pytest-qt==4.5.0 "numpy<2")
stamp="$venv/.tinviz-pins"
if [ -x "$venv/bin/python" ] && [ "$(cat "$stamp" 2>/dev/null)" = "${pins[*]}" ]; then
  echo "napari-venv: $venv is up to date"
  exit 0
fi
echo "napari-venv: installing ${pins[*]} into $venv"
rm -rf "$venv"
/usr/bin/python3 -m venv "$venv"
"$venv/bin/pip" install -q --disable-pip-version-check "${pins[@]}"
echo "${pins[*]}" > "$stamp"
