"""Versioned store of trained models: immutable, checksummed, with an atomic ACTIVE pointer.

The store keeps opaque artifact bytes; the caller serialises its model and must only
deserialise bytes returned by :meth:`ModelStore.load_artifact`, which verifies them.
Imports nothing from the service stack (no FastAPI, RQ or Redis).
"""

from __future__ import annotations

from model_store._store import (
    DEFAULT_ARM,
    Manifest,
    ModelStore,
    validate_arm,
    validate_version_id,
)
from model_store.errors import (
    IntegrityError,
    InvalidArmName,
    InvalidVersionId,
    StoreError,
    VersionNotFound,
)

__all__ = [
    "DEFAULT_ARM",
    "IntegrityError",
    "InvalidArmName",
    "InvalidVersionId",
    "Manifest",
    "ModelStore",
    "StoreError",
    "VersionNotFound",
    "validate_arm",
    "validate_version_id",
]
