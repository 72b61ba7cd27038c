#!/usr/bin/env bash
# The README's first command: set up and run the main job (label the example scene,
# write its heatmap picture to out/heatmap.png).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
.venv/bin/ers demo --out-dir out "$@"
