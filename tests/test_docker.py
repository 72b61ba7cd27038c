"""The deployment files, linted as written: hadolint on the Dockerfile and the compose
specification's JSON schema on both compose files (Docker itself does not run here)."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
DOCKER = REPO / "docker"
BIN = Path(sys.executable).parent


def _tool(name: str) -> str:
    found = shutil.which(name, path=str(BIN)) or shutil.which(name)
    if not found:
        pytest.fail(f"{name} is missing: ./scripts/setup.sh installs it (dev extras)")
    return found


def test_the_dockerfile_passes_hadolint() -> None:
    r = subprocess.run(
        [_tool("hadolint"), "--failure-threshold", "info", str(DOCKER / "Dockerfile")],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.parametrize("name", ["compose.yaml", "compose.worker.yaml"])
def test_compose_files_match_the_compose_schema(name: str) -> None:
    r = subprocess.run(
        [
            _tool("check-jsonschema"),
            "--builtin-schema",
            "vendor.compose-spec",
            str(DOCKER / name),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stdout + r.stderr


def test_deployment_files_agree_with_the_code() -> None:
    version = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"]
    dockerfile = (DOCKER / "Dockerfile").read_text()
    assert f"ARG ERS_VERSION={version}" in dockerfile
    main = yaml.safe_load((DOCKER / "compose.yaml").read_text())
    workers = yaml.safe_load((DOCKER / "compose.worker.yaml").read_text())
    for doc in (main, workers):
        for svc in doc["services"].values():
            if "image" in svc and "ers-placement" in svc["image"]:
                assert f"${{ERS_VERSION:-{version}}}" in svc["image"]
    # Redis is published with a password and append-only persistence
    redis = main["services"]["redis"]
    assert redis["ports"] and "--requirepass" in redis["command"]
    assert redis["command"][redis["command"].index("--appendonly") + 1] == "yes"
    # the store-side worker sees the data volume; labelling workers need only Redis
    store = main["services"]["store-worker"]
    assert "ers-store" in " ".join(store["command"])
    assert any(v.startswith("ers-data:") for v in store["volumes"])
    remote = workers["services"]["labeller"]
    assert "volumes" not in remote
    assert set(remote["environment"]) == {"ERS_REDIS_URL", "ERS_CACHE_DIR"}
    assert re.search(r"\$\{ERS_REDIS_HOST:\?", remote["environment"]["ERS_REDIS_URL"])
    # nothing secret or heavy goes into the build context
    ignored = (REPO / ".dockerignore").read_text().split()
    for entry in (".git", ".venv", "docker/.env", "data", ".cache"):
        assert entry in ignored
