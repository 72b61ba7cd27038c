#!/usr/bin/env bash
# The README's second command: set up, lint, type-check and run every test (slow ones too).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
export ERS_CACHE_DIR="${ERS_CACHE_DIR:-$PWD/.cache/ers}"
.venv/bin/ruff check .
.venv/bin/ruff format --check .
.venv/bin/mypy
# The browser tests (tests/service/test_web.py) drive the distribution's Chromium through
# Playwright (Playwright's own browser download cannot work here): install it when it is
# missing and we may; when we cannot, those tests fail with a message saying how.
if [ -z "${ERS_CHROMIUM:-}" ] && ! command -v chromium >/dev/null && ! command -v chromium-browser >/dev/null; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "test.sh: installing Chromium for the browser tests (apt-get install chromium)"
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
      || echo "test.sh: could not install Chromium; the browser tests will say how"
  fi
fi
.venv/bin/python -m pytest -q -ra --durations=15 "$@"
