#!/usr/bin/env bash
# Developer build: compile the engine with CMake into build/dev and copy the extension next to the
# Python sources, so that PYTHONPATH=src works without reinstalling. Users run `pip install .`.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
# nanobind's CMake package comes from the build isolation of `pip install .`, not the venv: install it
# (the range of pyproject.toml's build requirements) for this build.
"$PY" -c "import nanobind" 2>/dev/null || "$PY" -m pip install --quiet "nanobind>=2.4,<4"
# PESPH_NATIVE=OFF bash tools/build_inplace.sh builds the portable (scalar-fallback) engine.
cmake -S . -B build/dev -G Ninja -DCMAKE_BUILD_TYPE=Release -DPESPH_NATIVE="${PESPH_NATIVE:-ON}" -Dnanobind_DIR="$("$PY" -m nanobind --cmake_dir)" -DPython_EXECUTABLE="$("$PY" -c 'import sys; print(sys.executable)')" >/dev/null
cmake --build build/dev -j 2
# Replace atomically (new inode): processes that have the old module mapped keep running.
for so in build/dev/_engine*.so; do cp "$so" "src/pesph/.$(basename "$so").tmp" && mv -f "src/pesph/.$(basename "$so").tmp" "src/pesph/$(basename "$so")"; done
echo "built $(ls src/pesph/_engine*.so)"
