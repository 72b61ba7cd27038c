"""Durable store of labelled scenes posted to the service: ``<root>/<label id>.json``.

Each file is a label document (``ers.exact.LabelResult.to_json()``) plus ``label_id``,
``created`` (UTC, ISO 8601) and ``obstacle_count``; training reads every file as extra
labels next to the committed datasets. Files are written atomically, so a reader never
sees half a document. Ids are 32 lowercase hex digits; anything else (``..``, slashes)
is refused before a path is built.
"""

from __future__ import annotations

import json
import logging
import re
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from ers.errors import SceneError
from ers.fileio import atomic_write_json
from model_store.errors import StoreError

logger = logging.getLogger("ers.model_store")

LABEL_ID_RE = re.compile(r"^[0-9a-f]{32}$")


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
        return path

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
        """Summaries of every readable stored scene, oldest first."""
        out = []
        for label_id, doc in self._readable():
            out.append(
                LabelSummary(
                    id=label_id,
                    obstacle_count=int(doc.get("obstacle_count", 0)),
                    created=str(doc.get("created", "")),
                )
            )
        return sorted(out, key=lambda s: (s.created, s.id))

    def documents(self) -> list[dict[str, Any]]:
        """Every readable stored document (for training), in id order."""
        return [doc for _, doc in self._readable()]
