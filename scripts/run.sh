#!/usr/bin/env bash
# The README's first command: set up and run the whole system on this machine
# (private redis-server, workers on all cores, the HTTP API on 127.0.0.1:8000; the first
# model is trained from the committed datasets when the store is empty). Ctrl-C stops all.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
exec .venv/bin/ers serve "$@"
