"""A versioned, verified, file-system store of opaque model artifacts.

Layout under ``root``::

    root/<arm>/<version>/model.bin       artifact bytes (opaque; the caller serialises)
    root/<arm>/<version>/manifest.json   version, arm, created, sha256, size_bytes, fields
    root/<arm>/ACTIVE                    the active version id, one line of text
    root/<arm>/HISTORY.jsonl             append-only log of activations and rollbacks
    root/<arm>/.lock                     flock(2) lock file of the arm
    root/<arm>/.tmp-*                    in-progress (or abandoned) writes; never read

Guarantees:

* A version is written in a ``.tmp-*`` directory, fsynced, then renamed into place, so
  readers only ever see complete versions. Versions are never overwritten or changed.
* ``ACTIVE`` is replaced with ``os.replace`` after an fsync of the new file, and the
  directory is fsynced after it: a reader sees the old or the new id, never a mix.
* Version-number allocation, the whole publish, ``ACTIVE``/``HISTORY`` updates and
  :meth:`ModelStore.gc_incomplete` run under an exclusive ``flock`` on ``.lock``. Because
  a publisher holds the lock for as long as its temp directory exists, any ``.tmp-*``
  entry seen while holding the lock was left by a dead process and is safe to remove.
* :meth:`ModelStore.load_artifact` returns bytes only after their size and sha256 match
  the manifest; otherwise it logs the refusal (logger ``"model_store"``) and raises
  :class:`IntegrityError`.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import hmac
import json
import logging
import os
import re
import secrets
import shutil
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from ers.fileio import atomic_write_bytes, fsync_dir, umasked
from model_store.errors import (
    IntegrityError,
    InvalidArmName,
    InvalidVersionId,
    StoreError,
    VersionNotFound,
)

logger = logging.getLogger("model_store")

DEFAULT_ARM = "j2n6s300"
#: Version ids: sequence number, UTC creation time, random suffix. ASCII digits only.
VERSION_RE = re.compile(r"v[0-9]{4}-[0-9]{8}T[0-9]{6}Z-[0-9a-f]{8}", re.ASCII)
ARM_RE = re.compile(r"[a-z0-9][a-z0-9_-]{0,63}", re.ASCII)

ARTIFACT_NAME = "model.bin"
MANIFEST_NAME = "manifest.json"
ACTIVE_NAME = "ACTIVE"
HISTORY_NAME = "HISTORY.jsonl"
LOCK_NAME = ".lock"
TMP_PREFIX = ".tmp-"

MANIFEST_FORMAT = 1  # manifest.json schema version
MAX_SEQUENCE = 9999  # the id has four digits for the sequence number
MAX_MANIFEST_BYTES = 1_048_576  # bytes; a larger manifest is refused as corrupt
MAX_ACTIVE_BYTES = 4096  # bytes; ACTIVE holds one id
DEFAULT_LOCK_TIMEOUT_S = 60.0  # seconds to wait for the arm lock
_LOCK_POLL_S = 0.01  # seconds between non-blocking lock attempts
_FILE_MODE = 0o444  # artifact and manifest are read-only once written
_MANIFEST_KEYS = frozenset(
    {"manifest_format", "version", "arm", "created", "sha256", "size_bytes", "fields"}
)
_SHA256_RE = re.compile(r"[0-9a-f]{64}", re.ASCII)


def validate_version_id(version: object) -> str:
    """Return ``version`` if it is a well-formed version id, else raise InvalidVersionId.

    The check is a full match of an ASCII-only pattern, so ``"../etc"``, ``"..%2F.."``,
    a trailing newline or non-ASCII digits are all refused before touching the disk.
    """
    if not isinstance(version, str) or VERSION_RE.fullmatch(version) is None:
        raise InvalidVersionId(f"invalid model version id {version!r}")
    return version


def validate_arm(arm: object) -> str:
    """Return ``arm`` if it is a valid arm name, else raise InvalidArmName."""
    if not isinstance(arm, str) or ARM_RE.fullmatch(arm) is None:
        raise InvalidArmName(f"invalid arm name {arm!r}")
    return arm


@dataclass(frozen=True)
class Manifest:
    """What is known about one stored version.

    ``fields`` holds the caller's metadata (training-data hash, feature-set version,
    library versions, metrics, ...), exactly as it round-trips through JSON. Treat it as
    read-only: the dataclass is frozen but a dict cannot be.
    """

    version: str
    arm: str
    created: str  # UTC, ISO 8601
    sha256: str  # hex digest of the artifact bytes
    size_bytes: int
    fields: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> str:
        """The manifest as stored in ``manifest.json`` (stable key order)."""
        doc = {
            "manifest_format": MANIFEST_FORMAT,
            "version": self.version,
            "arm": self.arm,
            "created": self.created,
            "sha256": self.sha256,
            "size_bytes": self.size_bytes,
            "fields": self.fields,
        }
        try:
            return json.dumps(doc, indent=2, sort_keys=True, allow_nan=False) + "\n"
        except (TypeError, ValueError) as exc:
            raise StoreError(f"manifest fields are not strict JSON: {exc}") from exc

    @classmethod
    def from_json(cls, text: str | bytes) -> Manifest:
        """Parse and validate a manifest; raise IntegrityError if anything is off."""
        try:
            doc = json.loads(text)
        except (ValueError, UnicodeDecodeError) as exc:
            raise IntegrityError(f"manifest is not valid JSON: {exc}") from exc
        if not isinstance(doc, dict):
            raise IntegrityError("manifest is not a JSON object")
        if set(doc) != _MANIFEST_KEYS:
            raise IntegrityError(f"manifest keys {sorted(doc)} != {sorted(_MANIFEST_KEYS)}")
        if doc["manifest_format"] != MANIFEST_FORMAT:
            raise IntegrityError(f"unsupported manifest_format {doc['manifest_format']!r}")
        try:
            version = validate_version_id(doc["version"])
            arm = validate_arm(doc["arm"])
        except (InvalidVersionId, InvalidArmName) as exc:
            raise IntegrityError(f"manifest: {exc}") from exc
        created, sha256, size, fields = (
            doc["created"],
            doc["sha256"],
            doc["size_bytes"],
            doc["fields"],
        )
        if not isinstance(created, str):
            raise IntegrityError("manifest 'created' is not a string")
        try:
            datetime.fromisoformat(created)
        except ValueError as exc:
            raise IntegrityError(f"manifest 'created' is not ISO 8601: {created!r}") from exc
        if not isinstance(sha256, str) or _SHA256_RE.fullmatch(sha256) is None:
            raise IntegrityError("manifest 'sha256' is not a lowercase hex sha256 digest")
        if isinstance(size, bool) or not isinstance(size, int) or size < 0:
            raise IntegrityError("manifest 'size_bytes' is not a non-negative integer")
        if not isinstance(fields, dict):
            raise IntegrityError("manifest 'fields' is not a JSON object")
        return cls(version, arm, created, sha256, size, fields)


class ModelStore:
    """Immutable, verified model versions per arm, with an atomic ``ACTIVE`` pointer.

    Parameters
    ----------
    root:
        Directory of the store; created on the first publish. May be shared by several
        processes (and machines, if the file system honours ``flock`` and ``rename``).
    lock_timeout_s:
        How long to wait for an arm's lock before raising StoreError.

    Notes
    -----
    A version whose manifest cannot be read or validated is *skipped* by
    :meth:`list_versions` with a logged warning; :meth:`get_manifest` and
    :meth:`load_artifact` raise IntegrityError for it.
    """

    def __init__(self, root: Path, *, lock_timeout_s: float = DEFAULT_LOCK_TIMEOUT_S) -> None:
        self.root = Path(root)
        self.lock_timeout_s = lock_timeout_s

    def __repr__(self) -> str:
        return f"ModelStore(root={str(self.root)!r})"

    # ------------------------------------------------------------------ writing

    def publish(
        self,
        artifact: bytes,
        manifest_fields: Mapping[str, Any],
        *,
        arm: str = DEFAULT_ARM,
        activate: bool = False,
    ) -> Manifest:
        """Store ``artifact`` as a new immutable version and return its manifest.

        ``manifest_fields`` must be strict JSON (no NaN); it is stored as the manifest's
        ``fields``. With ``activate=True`` the new version becomes active in the same
        locked step.
        """
        arm_dir = self._arm_dir(arm)
        if not isinstance(artifact, bytes | bytearray | memoryview):
            raise StoreError(f"artifact must be bytes, not {type(artifact).__name__}")
        data = bytes(artifact)
        fields = _json_roundtrip(manifest_fields)
        arm_dir.mkdir(parents=True, exist_ok=True)
        with self._locked(arm_dir):
            seq = self._last_sequence(arm_dir) + 1
            if seq > MAX_SEQUENCE:
                raise StoreError(f"arm {arm!r} already holds {MAX_SEQUENCE} versions")
            now = datetime.now(UTC)
            version = f"v{seq:04d}-{now:%Y%m%dT%H%M%SZ}-{secrets.token_hex(4)}"
            manifest = Manifest(
                version=version,
                arm=arm,
                created=now.isoformat(timespec="microseconds"),
                sha256=hashlib.sha256(data).hexdigest(),
                size_bytes=len(data),
                fields=fields,
            )
            text = manifest.to_json()
            final = arm_dir / version
            if final.exists():  # cannot happen under the lock; never overwrite anyway
                raise StoreError(f"version {version} already exists")
            tmp = arm_dir / f"{TMP_PREFIX}{version}-{os.getpid()}"
            tmp.mkdir()
            try:
                _write_new_file(tmp / ARTIFACT_NAME, data)
                _write_new_file(tmp / MANIFEST_NAME, text.encode("utf-8"))
                fsync_dir(tmp)
                os.rename(tmp, final)
            except BaseException:
                shutil.rmtree(tmp, ignore_errors=True)
                raise
            fsync_dir(arm_dir)
            logger.info("published model %s/%s (%d bytes)", arm, version, len(data))
            if activate:
                self._set_active_locked(arm_dir, version, action="activate")
        return manifest

    def activate(self, version: str, arm: str = DEFAULT_ARM) -> Manifest:
        """Make ``version`` the active one after verifying its artifact.

        Raises VersionNotFound if it does not exist and IntegrityError if it does not
        verify; in both cases ``ACTIVE`` is left as it was. Activating the version that
        is already active is a no-op (no history entry).
        """
        arm_dir = self._arm_dir(arm)
        validate_version_id(version)
        if not (arm_dir / version).is_dir():
            raise VersionNotFound(f"model version {version} not found for arm {arm!r}")
        with self._locked(arm_dir):
            _, manifest = self._load_verified(arm_dir, arm, version)
            if self._read_active_lenient(arm_dir) != version:
                self._set_active_locked(arm_dir, version, action="activate")
        return manifest

    def rollback(self, arm: str = DEFAULT_ARM) -> str:
        """Re-activate the version that was active before the current one; return its id.

        ``HISTORY.jsonl`` is replayed as a stack: an activation pushes, a rollback pops,
        so repeated rollbacks walk further back. Raises StoreError when there is no
        earlier version, IntegrityError if it no longer verifies (``ACTIVE`` unchanged).
        """
        arm_dir = self._arm_dir(arm)
        if not arm_dir.is_dir():
            raise StoreError(f"no activation history for arm {arm!r}")
        with self._locked(arm_dir):
            stack = self._activation_stack(arm_dir)
            if len(stack) < 2:
                raise StoreError(f"no previously active version to roll back to for arm {arm!r}")
            target = stack[-2]
            if not (arm_dir / target).is_dir():
                raise VersionNotFound(f"model version {target} in history no longer exists")
            self._load_verified(arm_dir, arm, target)
            self._set_active_locked(arm_dir, target, action="rollback")
        return target

    def was_activated(self, version: str, arm: str = DEFAULT_ARM) -> bool:
        """Whether ``version`` is active now or was ever activated (HISTORY)."""
        arm_dir = self._arm_dir(arm)
        if self._read_active_lenient(arm_dir) == version:
            return True
        try:
            lines = (arm_dir / HISTORY_NAME).read_bytes().splitlines()
        except FileNotFoundError:
            return False
        for line in lines:
            try:
                rec = json.loads(line)
            except ValueError:
                continue
            if isinstance(rec, dict) and rec.get("version") == version:
                return True
        return False

    def gc_incomplete(self, arm: str = DEFAULT_ARM) -> list[str]:
        """Remove what interrupted writes left behind (``.tmp-*``); return their names.

        Safe while other processes publish: writers keep the arm lock for as long as
        their temp entries exist, and this runs under the same lock.
        """
        arm_dir = self._arm_dir(arm)
        if not arm_dir.is_dir():
            return []
        removed: list[str] = []
        with self._locked(arm_dir):
            for entry in sorted(arm_dir.iterdir()):
                if not entry.name.startswith(TMP_PREFIX):
                    continue
                if entry.is_dir() and not entry.is_symlink():
                    shutil.rmtree(entry)
                else:
                    entry.unlink()
                removed.append(entry.name)
            if removed:
                fsync_dir(arm_dir)
        for name in removed:
            logger.info("removed incomplete write %s/%s", arm, name)
        return removed

    # ------------------------------------------------------------------ reading

    def list_arms(self) -> list[str]:
        """Names of the arms that have a folder in the store, sorted."""
        if not self.root.is_dir():
            return []
        return sorted(
            p.name for p in self.root.iterdir() if p.is_dir() and ARM_RE.fullmatch(p.name)
        )

    def list_versions(self, arm: str = DEFAULT_ARM) -> list[Manifest]:
        """Manifests of all complete versions of ``arm``, oldest first.

        Temp directories are ignored. A version whose manifest is unreadable or invalid
        is skipped and a warning is logged (the artifact is not read here; use
        :meth:`verify` for that).
        """
        arm_dir = self._arm_dir(arm)
        if not arm_dir.is_dir():
            return []
        manifests: list[Manifest] = []
        for version in self._version_names(arm_dir):
            try:
                manifests.append(self._read_manifest(arm_dir, arm, version))
            except IntegrityError as exc:
                logger.warning("skipping model version %s/%s: %s", arm, version, exc)
        return manifests

    def get_manifest(self, version: str, arm: str = DEFAULT_ARM) -> Manifest:
        """The manifest of ``version`` (InvalidVersionId, VersionNotFound, IntegrityError)."""
        arm_dir = self._arm_dir(arm)
        validate_version_id(version)
        return self._read_manifest(arm_dir, arm, version)

    def active_version(self, arm: str = DEFAULT_ARM) -> str | None:
        """The active version id, or None when nothing was ever activated."""
        return self._read_active(self._arm_dir(arm))

    def active_token(self, arm: str = DEFAULT_ARM) -> tuple[str | None, float]:
        """A cheap change token: (active version id or None, mtime of ``ACTIVE``).

        Poll it and reload the model when it differs from the token seen at load time.
        The mtime is 0.0 when there is no ``ACTIVE`` file.
        """
        arm_dir = self._arm_dir(arm)
        path = arm_dir / ACTIVE_NAME
        try:
            with path.open("rb") as fh:
                mtime = os.fstat(fh.fileno()).st_mtime
                raw = fh.read(MAX_ACTIVE_BYTES + 1)
        except FileNotFoundError:
            return None, 0.0
        return _parse_active(raw, path), mtime

    def load_artifact(
        self, version: str | None = None, arm: str = DEFAULT_ARM
    ) -> tuple[bytes, Manifest]:
        """Return verified artifact bytes and the manifest (``version=None``: the active).

        The size and sha256 are checked against the manifest before returning; on
        mismatch the refusal is logged and IntegrityError raised. VersionNotFound if
        ``version`` is None and no version is active.
        """
        arm_dir = self._arm_dir(arm)
        if version is None:
            version = self._read_active(arm_dir)
            if version is None:
                raise VersionNotFound(f"no active model version for arm {arm!r}")
        else:
            validate_version_id(version)
        return self._load_verified(arm_dir, arm, version)

    def verify(self, version: str, arm: str = DEFAULT_ARM) -> Manifest:
        """Check ``version``'s artifact against its manifest; return the manifest."""
        return self.load_artifact(version, arm)[1]

    # ------------------------------------------------------------------ internals

    def _arm_dir(self, arm: str) -> Path:
        return self.root / validate_arm(arm)

    @staticmethod
    def _version_names(arm_dir: Path) -> list[str]:
        # Fixed-width sequence number first, so lexical order is publication order.
        return sorted(
            p.name for p in arm_dir.iterdir() if VERSION_RE.fullmatch(p.name) and p.is_dir()
        )

    def _last_sequence(self, arm_dir: Path) -> int:
        names = self._version_names(arm_dir)
        return int(names[-1][1:5]) if names else 0

    @staticmethod
    def _read_manifest(arm_dir: Path, arm: str, version: str) -> Manifest:
        vdir = arm_dir / version
        if not vdir.is_dir():
            raise VersionNotFound(f"model version {version} not found for arm {arm!r}")
        try:
            with (vdir / MANIFEST_NAME).open("rb") as fh:
                raw = fh.read(MAX_MANIFEST_BYTES + 1)
        except FileNotFoundError as exc:
            raise IntegrityError(f"model version {arm}/{version} has no manifest") from exc
        if len(raw) > MAX_MANIFEST_BYTES:
            raise IntegrityError(f"manifest of {arm}/{version} exceeds {MAX_MANIFEST_BYTES} B")
        manifest = Manifest.from_json(raw)
        if manifest.version != version or manifest.arm != arm:
            raise IntegrityError(
                f"manifest of {arm}/{version} names {manifest.arm}/{manifest.version}"
            )
        return manifest

    def _load_verified(self, arm_dir: Path, arm: str, version: str) -> tuple[bytes, Manifest]:
        try:
            manifest = self._read_manifest(arm_dir, arm, version)
            path = arm_dir / version / ARTIFACT_NAME
            try:
                with path.open("rb") as fh:
                    size = os.fstat(fh.fileno()).st_size
                    if size != manifest.size_bytes:
                        raise IntegrityError(
                            f"artifact of {arm}/{version} is {size} bytes, "
                            f"manifest says {manifest.size_bytes}"
                        )
                    data = fh.read(manifest.size_bytes + 1)
            except FileNotFoundError as exc:
                raise IntegrityError(f"model version {arm}/{version} has no artifact") from exc
            if len(data) != manifest.size_bytes:
                raise IntegrityError(
                    f"artifact of {arm}/{version} read {len(data)} bytes, "
                    f"manifest says {manifest.size_bytes}"
                )
            digest = hashlib.sha256(data).hexdigest()
            if not hmac.compare_digest(digest, manifest.sha256):
                raise IntegrityError(
                    f"artifact of {arm}/{version} has sha256 {digest}, "
                    f"manifest says {manifest.sha256}"
                )
        except IntegrityError as exc:
            logger.error("refusing to load model %s/%s: %s", arm, version, exc)
            raise
        return data, manifest

    @staticmethod
    def _read_active(arm_dir: Path) -> str | None:
        path = arm_dir / ACTIVE_NAME
        try:
            with path.open("rb") as fh:
                raw = fh.read(MAX_ACTIVE_BYTES + 1)
        except FileNotFoundError:
            return None
        return _parse_active(raw, path)

    @classmethod
    def _read_active_lenient(cls, arm_dir: Path) -> str | None:
        """Like :meth:`_read_active`, but a corrupt ACTIVE counts as none (so it can be fixed)."""
        try:
            return cls._read_active(arm_dir)
        except IntegrityError as exc:
            logger.warning("ignoring corrupt active pointer: %s", exc)
            return None

    def _set_active_locked(self, arm_dir: Path, version: str, *, action: str) -> None:
        """Replace ACTIVE, then append to HISTORY (caller holds the lock).

        ACTIVE first: if the process dies in between, the history only lacks the last
        entry, and :meth:`_activation_stack` reconciles it with ACTIVE.
        """
        previous = self._read_active_lenient(arm_dir)
        _atomic_write(arm_dir, ACTIVE_NAME, (version + "\n").encode("ascii"))
        record = {
            "action": action,
            "version": version,
            "previous": previous,
            "at": datetime.now(UTC).isoformat(timespec="microseconds"),
        }
        _append_line(arm_dir / HISTORY_NAME, json.dumps(record, sort_keys=True))
        logger.info("%s: model %s/%s is now active", action, arm_dir.name, version)

    def _activation_stack(self, arm_dir: Path) -> list[str]:
        stack: list[str] = []
        path = arm_dir / HISTORY_NAME
        try:
            lines = path.read_bytes().splitlines()
        except FileNotFoundError:
            lines = []
        for lineno, line in enumerate(lines, start=1):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
                action = rec["action"]
                version = validate_version_id(rec["version"])
            except (ValueError, TypeError, KeyError) as exc:
                logger.warning("ignoring bad line %d of %s: %s", lineno, path, exc)
                continue
            if action == "rollback" and stack:
                stack.pop()
            elif action != "activate":
                logger.warning("ignoring unknown action %r on line %d of %s", action, lineno, path)
                continue
            if not stack or stack[-1] != version:
                stack.append(version)
        active = self._read_active_lenient(arm_dir)
        if active is not None and (not stack or stack[-1] != active):
            stack.append(active)
        return stack

    @contextlib.contextmanager
    def _locked(self, arm_dir: Path) -> Iterator[None]:
        """Exclusive flock on ``arm_dir/.lock``; each call opens its own descriptor.

        flock locks belong to the open file description, so threads of one process
        exclude each other too. Not re-entrant: never nest for the same arm.
        """
        fd = os.open(arm_dir / LOCK_NAME, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            deadline = time.monotonic() + self.lock_timeout_s
            while True:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except OSError as exc:
                    if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                        raise
                    if time.monotonic() >= deadline:
                        raise StoreError(
                            f"could not lock {arm_dir / LOCK_NAME} within {self.lock_timeout_s} s"
                        ) from exc
                    time.sleep(_LOCK_POLL_S)
            try:
                yield
            finally:
                fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)


def _json_roundtrip(fields: Mapping[str, Any]) -> dict[str, Any]:
    """Copy ``fields`` through strict JSON, so the returned manifest equals the stored one."""
    if not isinstance(fields, Mapping):
        raise StoreError(f"manifest_fields must be a mapping, not {type(fields).__name__}")
    bad = [k for k in fields if not isinstance(k, str)]
    if bad:
        raise StoreError(f"manifest_fields keys must be strings, got {bad!r}")
    try:
        copied = json.loads(json.dumps(dict(fields), allow_nan=False))
    except (TypeError, ValueError) as exc:
        raise StoreError(f"manifest_fields are not strict JSON: {exc}") from exc
    assert isinstance(copied, dict)
    return copied


def _parse_active(raw: bytes, path: Path) -> str:
    try:
        text = raw.decode("ascii").strip()
        return validate_version_id(text)
    except (UnicodeDecodeError, InvalidVersionId) as exc:
        raise IntegrityError(f"{path} does not hold a valid version id") from exc


def _write_new_file(path: Path, data: bytes, mode: int = _FILE_MODE) -> None:
    """Create ``path`` (must not exist), write, fsync, and set its ``mode``."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o644)
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view) :]
        os.fchmod(fd, umasked(mode))
        os.fsync(fd)
    finally:
        os.close(fd)


def _atomic_write(directory: Path, name: str, data: bytes) -> None:
    """Replace ``directory/name`` by ``data`` (temp file named with ``TMP_PREFIX``, so
    recovery sweeps a leftover; fsync, os.replace, fsync dir): the project's one helper."""
    atomic_write_bytes(directory / name, data, tmp_prefix=f"{TMP_PREFIX}{name}-")


def _append_line(path: Path, line: str) -> None:
    """Append one line with a single write on an O_APPEND descriptor, then fsync."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND | os.O_CLOEXEC, 0o644)
    try:
        os.write(fd, (line + "\n").encode("utf-8"))
        os.fsync(fd)
    finally:
        os.close(fd)
