"""Opaque, tamper-evident cursors for paginated lists (``GET /v1/labels``).

A cursor is the position after which the next page starts (the last entry's creation
time and id), base64url-encoded and signed with HMAC-SHA256 under a key kept in the data
dir (``<data dir>/cursor.key``, 0600, made on first use), so every API process of one
deployment, and a restarted one, accepts the cursors of the others. A cursor that was
altered, truncated or made up fails its signature and is refused (422), never followed.
"""

from __future__ import annotations

import base64
import contextlib
import hashlib
import hmac
import json
import os
import secrets
from pathlib import Path

SIGNATURE_BYTES = 16


class BadCursor(ValueError):
    """A cursor that this deployment did not make (or that was altered)."""


class CursorCodec:
    def __init__(self, key_path: Path) -> None:
        self.key_path = Path(key_path)
        self._key: bytes | None = None

    def _load_key(self) -> bytes:
        if self._key is None:
            self.key_path.parent.mkdir(parents=True, exist_ok=True)
            with contextlib.suppress(FileExistsError):
                fd = os.open(self.key_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
                with os.fdopen(fd, "w") as f:
                    f.write(secrets.token_hex(32))
                    f.flush()
                    os.fsync(f.fileno())
            text = self.key_path.read_text().strip()
            if len(text) < 32:  # a key file being written by another process right now
                raise BadCursor("the cursor key is not ready; retry")
            self._key = text.encode()
        return self._key

    def _sign(self, payload: bytes) -> bytes:
        return hmac.new(self._load_key(), payload, hashlib.sha256).digest()[:SIGNATURE_BYTES]

    def encode(self, created: str, item_id: str) -> str:
        payload = json.dumps([created, item_id], separators=(",", ":")).encode()
        token = payload + self._sign(payload)
        return base64.urlsafe_b64encode(token).decode().rstrip("=")

    def decode(self, cursor: str) -> tuple[str, str]:
        try:
            raw = base64.urlsafe_b64decode(cursor + "=" * (-len(cursor) % 4))
        except (ValueError, TypeError):
            raise BadCursor("not a cursor of this service") from None
        payload, sig = raw[:-SIGNATURE_BYTES], raw[-SIGNATURE_BYTES:]
        if len(raw) <= SIGNATURE_BYTES or not hmac.compare_digest(sig, self._sign(payload)):
            raise BadCursor("not a cursor of this service (altered, truncated or made up)")
        created, item_id = json.loads(payload)
        return str(created), str(item_id)
