#!/usr/bin/env bash
# The README's second command: set up, lint, type-check and run every test (slow ones too).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
export ERS_CACHE_DIR="${ERS_CACHE_DIR:-$PWD/.cache/ers}"
.venv/bin/ruff check .
.venv/bin/ruff format --check .
.venv/bin/mypy
.venv/bin/python -m pytest -q -ra "$@"
