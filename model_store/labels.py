"""Durable store of labelled scenes posted to the service: ``<root>/<label id>.json``.

Listing reads ``<root>/index.jsonl`` (one line per label: id, obstacle count, created),
appended under a lock after each label file is written, not every label file. When the
index does not match the label files (a crash between the two writes, a file removed by
hand, a torn line), it is rebuilt from the files and replaced atomically.

Each file is a label document (``ers.exact.LabelResult.to_json()``) plus ``label_id``,
``created`` (UTC, ISO 8601) and ``obstacle_count``; training reads every file as extra
labels next to the committed datasets. Files are written atomically, so a reader never
sees half a document. Ids are 32 lowercase hex digits; anything else (``..``, slashes)
is refused before a path is built.
"""

from __future__ import annotations

import fcntl
import json
import logging
import os
import re
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from ers.errors import SceneError
from ers.fileio import atomic_write_bytes, atomic_write_json
from model_store.errors import StoreError

logger = logging.getLogger("ers.model_store")

LABEL_ID_RE = re.compile(r"^[0-9a-f]{32}$")
INDEX_NAME = "index.jsonl"


class LabelNotFound(StoreError):
    """No labelled scene with this id (or the id is malformed)."""


def new_label_id() -> str:
    """A fresh random label id (32 hex digits)."""
    return uuid.uuid4().hex


def is_label_id(value: str) -> bool:
    return LABEL_ID_RE.fullmatch(value) is not None


@dataclass(frozen=True)
class LabelSummary:
    """One entry of :meth:`LabelStore.list`."""

    id: str
    obstacle_count: int
    created: str

    def to_json(self) -> dict[str, Any]:
        return {"id": self.id, "obstacle_count": self.obstacle_count, "created": self.created}


class LabelStore:
    """Labelled scenes under ``root`` (created on the first write)."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        #: (folder mtime, index mtime, index size) -> the sorted summaries it gave: the
        #: folder changes when a label file is added, replaced or removed, the index when
        #: it is appended to or rebuilt; while neither changes the list is reused
        self._cache: tuple[tuple[int, int, int], list[LabelSummary]] | None = None

    def __repr__(self) -> str:
        return f"LabelStore(root={str(self.root)!r})"

    def path(self, label_id: str) -> Path:
        if not is_label_id(label_id):
            raise LabelNotFound(f"no labelled scene {label_id!r} (ids are 32 hex digits)")
        return self.root / f"{label_id}.json"

    def exists(self, label_id: str) -> bool:
        return is_label_id(label_id) and self.path(label_id).is_file()

    def write(self, label_id: str, label_doc: dict[str, Any]) -> Path:
        """Store ``label_doc`` (a ``LabelResult.to_json()``) atomically; return the path."""
        path = self.path(label_id)
        doc = dict(label_doc)
        doc["label_id"] = label_id
        doc["created"] = datetime.now(UTC).isoformat(timespec="seconds")
        doc["obstacle_count"] = len(doc.get("scene", {}).get("obstacles", []))
        atomic_write_json(path, doc)
        summary = LabelSummary(label_id, doc["obstacle_count"], doc["created"])
        with self._index_lock(), open(self.root / INDEX_NAME, "a", encoding="utf-8") as f:
            f.write(json.dumps(summary.to_json(), separators=(",", ":")) + "\n")
            f.flush()
            os.fsync(f.fileno())
        return path

    # ------------------------------------------------------------------ the index
    def _index_lock(self) -> Any:
        import contextlib

        @contextlib.contextmanager
        def lock() -> Iterator[None]:
            self.root.mkdir(parents=True, exist_ok=True)
            with open(self.root / ".index.lock", "a") as f:
                fcntl.flock(f, fcntl.LOCK_EX)
                try:
                    yield
                finally:
                    fcntl.flock(f, fcntl.LOCK_UN)

        return lock()

    def _read_index(self) -> tuple[list[LabelSummary], set[str]] | None:
        """The index's entries and the ids it marks unreadable, or None when it is missing
        or damaged."""
        try:
            text = (self.root / INDEX_NAME).read_text(encoding="utf-8")
        except FileNotFoundError:
            return None
        out: dict[str, LabelSummary] = {}
        skipped: set[str] = set()
        for line in text.splitlines():
            try:
                e = json.loads(line)
                if e.get("skip") is True and is_label_id(e["id"]):
                    skipped.add(e["id"])
                    continue
                s = LabelSummary(str(e["id"]), int(e["obstacle_count"]), str(e["created"]))
            except (ValueError, KeyError, TypeError, AttributeError):
                return None
            if not is_label_id(s.id):
                return None
            out[s.id] = s
        return list(out.values()), skipped - set(out)

    def _rebuild_index(self) -> list[LabelSummary]:
        entries, bad = self._summaries_from_files()
        lines = [json.dumps(e.to_json(), separators=(",", ":")) for e in entries]
        # unreadable files are listed as skipped, so that they do not look like a
        # mismatch (and a rebuild) at every listing
        lines += [json.dumps({"id": i, "skip": True}) for i in sorted(bad)]
        atomic_write_bytes(self.root / INDEX_NAME, "".join(f"{x}\n" for x in lines).encode())
        logger.warning(
            "label index of %s rebuilt from %d files (%d unreadable, skipped)",
            self.root,
            len(entries) + len(bad),
            len(bad),
        )
        return entries

    def _current_index(self) -> list[LabelSummary] | None:
        got = self._read_index()
        if got is None:
            return None
        entries, skipped = got
        if {e.id for e in entries} | skipped != set(self.ids()):
            return None
        return entries

    def _indexed(self) -> list[LabelSummary]:
        """Every label's summary from the index (rebuilt when it disagrees with the files),
        oldest first."""
        if not self.root.is_dir():
            return []
        stamp = self._stamp()
        if self._cache is not None and self._cache[0] == stamp:
            return self._cache[1]
        entries = self._current_index()
        if entries is None:
            with self._index_lock():
                entries = self._current_index()
                if entries is None:
                    # not cached: a label written during the rebuild is seen next time
                    self._cache = None
                    return sorted(self._rebuild_index(), key=lambda s: (s.created, s.id))
        out = sorted(entries, key=lambda s: (s.created, s.id))
        self._cache = (stamp, out)
        return out

    def _stamp(self) -> tuple[int, int, int]:
        try:
            idx = os.stat(self.root / INDEX_NAME)
            index = (idx.st_mtime_ns, idx.st_size)
        except FileNotFoundError:
            index = (0, -1)
        return (os.stat(self.root).st_mtime_ns, *index)

    def page(
        self, limit: int, after: tuple[str, str] | None = None
    ) -> tuple[list[LabelSummary], bool]:
        """Up to ``limit`` summaries after the position ``(created, id)``, oldest first, and
        whether more follow."""
        entries = self._indexed()
        if after is not None:
            entries = [e for e in entries if (e.created, e.id) > after]
        return entries[:limit], len(entries) > limit

    def read(self, label_id: str) -> dict[str, Any]:
        """The stored document; LabelNotFound when absent, SceneError when unreadable."""
        path = self.path(label_id)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise LabelNotFound(f"no labelled scene {label_id!r}") from None
        except OSError as exc:
            raise StoreError(f"cannot read labelled scene {label_id}: {exc}") from exc
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as exc:
            raise SceneError(f"labelled scene {label_id} is not valid JSON: {exc}") from None
        if not isinstance(doc, dict):
            raise SceneError(f"labelled scene {label_id} is not a JSON object")
        return doc

    def ids(self) -> list[str]:
        """Every stored id, sorted."""
        if not self.root.is_dir():
            return []
        return sorted(
            p.stem for p in self.root.iterdir() if p.suffix == ".json" and is_label_id(p.stem)
        )

    def _readable(self) -> Iterator[tuple[str, dict[str, Any]]]:
        """(id, document) of every stored scene that can be read; an unreadable file is
        logged and skipped (the store's fault, not the client's)."""
        for label_id in self.ids():
            try:
                yield label_id, self.read(label_id)
            except (SceneError, StoreError) as exc:
                logger.error("skipping stored label %s: %s", label_id, exc)

    def summaries(self) -> list[LabelSummary]:
        """Summaries of every stored scene, oldest first (from the index)."""
        return self._indexed()

    def _summaries_from_files(self) -> tuple[list[LabelSummary], set[str]]:
        """Summaries of every readable stored scene, read from the files, oldest first,
        and the ids of the unreadable ones (logged)."""
        out = []
        bad: set[str] = set()
        for label_id in self.ids():
            try:
                doc = self.read(label_id)
            except (SceneError, StoreError) as exc:
                logger.error("skipping stored label %s: %s", label_id, exc)
                bad.add(label_id)
                continue
            out.append(
                LabelSummary(
                    id=label_id,
                    obstacle_count=int(doc.get("obstacle_count", 0)),
                    created=str(doc.get("created", "")),
                )
            )
        return sorted(out, key=lambda s: (s.created, s.id)), bad

    def documents(self) -> list[dict[str, Any]]:
        """Every readable stored document (for training), in id order."""
        return [doc for _, doc in self._readable()]
