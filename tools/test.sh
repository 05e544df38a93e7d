#!/usr/bin/env bash
# Set up, then run the default test suite (slow validation runs are opt-in: add `-m slow`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
.venv/bin/python -m pytest -q tests "$@"
