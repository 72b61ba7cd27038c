"""A small LRU of estimate responses, per API process.

An estimate is a pure function of (model version, scene, top_k, current position, media
type), and a wheelchair controller re-posts the same scene many times a second while
nothing moves. Answers are kept by a digest of the validated request's canonical JSON
(so whitespace or key order do not matter) together with the model version; a new
model means new keys, so a stale answer is never served. Bounded by entries and bytes.

The same class keeps the estimated grids themselves (``ServiceState.grids``), keyed by
model version and scene: a controller whose wheelchair moves re-posts an unchanged scene
with a new ``current_position``, and only the ranking depends on that.
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from collections.abc import Callable, Sized
from typing import Generic, TypeVar

V = TypeVar("V")


def _length(value: object) -> int:
    assert isinstance(value, Sized)
    return len(value)


class ResponseCache(Generic[V]):
    """LRU of values by key, bounded by entries and by ``size(value)`` bytes in all."""

    def __init__(
        self, max_entries: int, max_bytes: int, size: Callable[[V], int] = _length
    ) -> None:
        self.max_entries = max_entries
        self.max_bytes = max_bytes
        self._size = size
        self._items: OrderedDict[bytes, V] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()

    @staticmethod
    def key(model_version: str, media_type: str, canonical_request: str) -> bytes:
        h = hashlib.blake2b(digest_size=20)
        for part in (model_version, media_type, canonical_request):
            h.update(part.encode())
            h.update(b"\0")
        return h.digest()

    def get(self, key: bytes) -> V | None:
        if self.max_entries == 0:
            return None
        with self._lock:
            value = self._items.get(key)
            if value is not None:
                self._items.move_to_end(key)
            return value

    def put(self, key: bytes, value: V) -> None:
        size = self._size(value)
        if self.max_entries == 0 or size > self.max_bytes // 4:
            return  # off, or one answer would crowd out the rest
        with self._lock:
            old = self._items.pop(key, None)
            if old is not None:
                self._bytes -= self._size(old)
            self._items[key] = value
            self._bytes += size
            while len(self._items) > self.max_entries or self._bytes > self.max_bytes:
                _, dropped = self._items.popitem(last=False)
                self._bytes -= self._size(dropped)

    def __len__(self) -> int:
        return len(self._items)
