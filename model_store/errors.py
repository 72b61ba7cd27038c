"""Errors of the model store.

All of them derive from :class:`ers.errors.ErsError`, so the service's single exception
handler maps them like every other domain error. :class:`IntegrityError` means the store
refused to hand out bytes it could not verify: never catch it to "load anyway".
"""

from __future__ import annotations

from ers.errors import ErsError


class StoreError(ErsError):
    """Base class of every error raised on purpose by ``model_store``.

    Raised as is for store-level problems: no previous version to roll back to, the
    lock could not be taken in time, a version number overflow, fields that are not JSON.
    """


class VersionNotFound(StoreError):
    """A well-formed version id (or the active version) does not exist in the arm."""


class IntegrityError(StoreError):
    """Stored data failed verification: digest or size mismatch, missing or bad manifest.

    Do not catch this to fall back to reading the bytes anyway; the artifact may be a
    tampered pickle.
    """


class InvalidVersionId(StoreError, ValueError):
    """A version id does not match ``^v[0-9]{4}-[0-9]{8}T[0-9]{6}Z-[0-9a-f]{8}$``."""


class InvalidArmName(StoreError, ValueError):
    """An arm name does not match ``^[a-z0-9][a-z0-9_-]{0,63}$``."""
