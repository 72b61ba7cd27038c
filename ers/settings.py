"""Settings of the domain core, read from ``ERS_*`` environment variables.

The service's :class:`service.settings.Settings` extends :class:`CoreSettings`, so every
``ERS_*`` setting of the project lives in one pydantic-settings model; the core reads
only its own part (it may not import the service).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


def _default_cache_dir() -> Path:
    return Path.home() / ".cache" / "ers"


class CoreSettings(BaseSettings):
    """What the domain core reads.

    Attributes
    ----------
    cache_dir:
        ``ERS_CACHE_DIR``: the labeller's goal and empty-scene caches and numba's compiled
        functions (default ``~/.cache/ers``); a cache, safe to delete.
    """

    model_config = SettingsConfigDict(env_prefix="ERS_", extra="ignore")

    cache_dir: Path = Field(default_factory=_default_cache_dir)


@lru_cache(maxsize=8)
def _core_settings(_environment_key: str | None) -> CoreSettings:
    return CoreSettings()


def core_settings() -> CoreSettings:
    """The core's settings, read once per value of the environment variables they use."""
    import os

    return _core_settings(os.environ.get("ERS_CACHE_DIR"))
