#!/usr/bin/env bash
# Developer build: compile the engine with CMake into build/dev and copy the extension next to the
# Python sources, so that PYTHONPATH=src works without reinstalling. Users run `pip install .`.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
cmake -S . -B build/dev -G Ninja -DCMAKE_BUILD_TYPE=Release -DPython_EXECUTABLE="$("$PY" -c 'import sys; print(sys.executable)')" >/dev/null
cmake --build build/dev -j 2
cp build/dev/_engine*.so src/pesph/
echo "built $(ls src/pesph/_engine*.so)"
