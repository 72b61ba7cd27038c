"""Retraining inputs: the committed datasets plus the labels store posted to the service.

The training itself is ``ers.learn.training.train_and_publish`` (train, evaluate on the held-out
set, publish, activate only when not worse).
"""

from __future__ import annotations

from pathlib import Path

from ers.exact import LabelResult
from model_store.labels import LabelStore


def stored_labels(labels_dir: Path) -> list[LabelResult]:
    """Every labelled scene posted to the service (the durable labels store)."""
    return [LabelResult.from_json(doc) for doc in LabelStore(labels_dir).documents()]


def dataset_dirs(datasets_dir: Path | None) -> tuple[list[Path], Path | None]:
    """(training folders, evaluation folder or None) of a datasets root."""
    if datasets_dir is None:
        return [], None
    train_dir = Path(datasets_dir) / "train"
    eval_dir = Path(datasets_dir) / "eval"
    return ([train_dir] if train_dir.is_dir() else []), (eval_dir if eval_dir.is_dir() else None)
