#!/usr/bin/env bash
# Set up pesph on a fresh clone: a virtual environment in .venv with the package (its C++ engine
# compiled by scikit-build-core + nanobind + OpenMP) and the test dependencies. Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
# Non-editable install: tests and runs use exactly what a user gets from `pip install .`.
.venv/bin/python -m pip install --quiet ".[test]"
.venv/bin/python -c "import pesph._engine as e; print('pesph engine ready, OpenMP threads:', e.get_max_threads())"
