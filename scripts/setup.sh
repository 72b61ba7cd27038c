#!/usr/bin/env bash
# Create .venv (if missing) and install the project with its dev tools. Idempotent, and
# quick when nothing changed: pip runs only when pyproject.toml, client/pyproject.toml or
# the Python differ from the stamp of the last successful install (.venv/.ers-setup-stamp).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
STAMP=.venv/.ers-setup-stamp
# the stamp: pyproject's hash, the Python, and whether our packages are importable
CHECK='import sys, importlib.util as u
ok = all(u.find_spec(m) for m in ("ers", "service", "worker", "model_store", "ers_cli", "ers_client"))
print(sys.version.split()[0], "ok" if ok else "missing")'
WANT="$(cat pyproject.toml client/pyproject.toml | sha256sum | cut -d' ' -f1) $(.venv/bin/python -c "$CHECK")"
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$WANT" ]; then
  exit 0
fi
rm -f "$STAMP"
.venv/bin/python -m pip install --quiet --disable-pip-version-check --upgrade pip
.venv/bin/python -m pip install --quiet --disable-pip-version-check -e '.[dev]' -e ./client
printf '%s\n' "$WANT" > "$STAMP"
