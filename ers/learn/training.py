"""Training the estimator from labelled datasets and publishing it to the model store.

The empty-scene map the ``free_ers`` / ``open_ers`` features need is the exact label of
the scene without obstacles on the default grid. It is read from
``datasets/empty/scene-0000.json`` when that file matches the labeller (it is committed, so
a fresh clone trains without PyBullet work), and otherwise computed by the exact labeller
(cached in ``ERS_CACHE_DIR``).
"""

from __future__ import annotations

import hashlib
import platform
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any, Literal

from ers.errors import ErsError
from ers.estimate.estimator import (
    DEFAULT_FEATURES,
    ESTIMATOR_FEATURE_VERSION,
    ErsEstimator,
    FreeMap,
)
from ers.exact import (
    ExactLabeller,
    LabelResult,
    PlannerConfig,
)
from ers.fileio import atomic_write_json
from ers.learn.datasets import dataset_digest, load_dataset
from ers.learn.evaluation import evaluate, not_worse
from ers.scene import Grid, Scene, Target
from ers.settings import EMPTY_LABEL_NAME, empty_label_path

#: IK goals behind the ``goal_ers`` feature: a light capability map (8 rolls, 4 seeds, no
#: repair tier) that the feature's first ``GOALS_KEPT`` goals per direction come from; it
#: is a feature, not the ground truth, and costs seconds instead of minutes per grid.
FEATURE_GOALS = PlannerConfig(rolls=8, ik_seeds=4, max_goals=6, repair_rolls=0, edge_samples=0)

Activation = Literal["never", "if_not_worse", "always"]


def empty_label(
    datasets_root: Path | None,
    *,
    target: Target | None = None,
    base_z: float = 0.0,
    processes: int | None = None,
) -> LabelResult:
    """The exact label of the empty scene on the default grid (read or computed).

    The committed ``datasets/empty`` label is used when it was made by this labeller with
    the default configuration; it also primes the labeller's cache of the empty-scene
    bound, so that labelling a scene on the default grid does not plan the empty scene
    again.
    """
    import json

    target = target or Target()
    scene = Scene(target=target, obstacles=[], table=None, base_z=base_z, grid=Grid())
    with ExactLabeller(processes=processes) as labeller:
        path = empty_label_path(datasets_root)
        if path is not None and path.exists():
            lab = LabelResult.from_json(json.loads(path.read_text()))
            if lab.scene.digest() == scene.digest() and labeller.is_bound_label(lab):
                labeller.prime_bound(lab)
                return lab
        return labeller.empty_label(target, base_z)


def write_empty_label(datasets_root: Path, processes: int | None = None) -> Path:
    lab = empty_label(None, processes=processes)
    path = Path(datasets_root) / EMPTY_LABEL_NAME
    atomic_write_json(path, lab.to_json())
    return path


def free_map(
    datasets_root: Path | None, *, target: Target | None = None, base_z: float = 0.0
) -> FreeMap:
    """The empty-scene map with the goal spheres of the capability cache (computed with
    the exact labeller's IK and PyBullet when not cached)."""
    from ers.exact import grid_goals
    from ers.robot.spheres import GoalSpheres

    target = target or Target()
    label = empty_label(datasets_root, target=target, base_z=base_z)
    goals = grid_goals(target, base_z, Grid(), FEATURE_GOALS)
    return FreeMap.from_label(label, GoalSpheres.from_goals(goals, Grid(), base_z))


def library_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for dist in ("numpy", "scikit-learn", "joblib", "ers-placement"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "unknown"
    return out


@dataclass
class TrainResult:
    estimator: ErsEstimator
    manifest: Any  # model_store.Manifest when published
    metrics: dict[str, Any] | None
    activated: bool
    reason: str
    seconds: float


def train(
    train_dirs: Sequence[Path],
    *,
    datasets_root: Path | None = None,
    seed: int = 0,
    n_estimators: int = 200,
    feature_names: Sequence[str] = DEFAULT_FEATURES,
    n_jobs: int | None = None,
    extra_labels: Sequence[LabelResult] = (),
) -> tuple[ErsEstimator, dict[str, Any]]:
    """Fit an estimator on every scene of ``train_dirs`` (plus ``extra_labels``)."""
    labels: list[LabelResult] = list(extra_labels)
    digests = {}
    for d in train_dirs:
        labels.extend(load_dataset(Path(d)))
        digests[str(d)] = dataset_digest(Path(d))
    if not labels:
        raise ErsError("no training scenes")
    versions = {str(lab.provenance.get("labeller_version")) for lab in labels}
    free = free_map(datasets_root)
    est = ErsEstimator(
        n_estimators=n_estimators, feature_names=feature_names, random_state=seed, n_jobs=n_jobs
    )
    est.fit(labels, free)
    h = hashlib.sha256()
    for key in sorted(digests):
        h.update(digests[key].encode())
    for lab in extra_labels:
        h.update(lab.scene.digest().encode())
    info = {
        "training_data_sha256": h.hexdigest(),
        "training_datasets": digests,
        "training_scenes": len(labels),
        "training_examples": est.n_training_examples_,
        "labeller_versions": sorted(versions),
        "feature_set_version": ESTIMATOR_FEATURE_VERSION,
        "feature_names": list(est.feature_names),
        "n_estimators": n_estimators,
        "random_state": seed,
        "fit_seconds": round(est.fit_seconds_, 3),
        "library_versions": library_versions(),
        "planner_config": PlannerConfig().to_dict(),
    }
    return est, info


def train_and_publish(
    store: Any,
    train_dirs: Sequence[Path],
    eval_dir: Path | None,
    *,
    datasets_root: Path | None = None,
    activation: Activation = "if_not_worse",
    seed: int = 0,
    n_estimators: int = 200,
    n_jobs: int | None = None,
    extra_labels: Sequence[LabelResult] = (),
    progress: Callable[[str], None] | None = None,
    extra_fields: dict[str, Any] | None = None,
) -> TrainResult:
    """Train, evaluate on ``eval_dir``, publish a new immutable version to ``store``
    (a ``model_store.ModelStore``) and activate it per ``activation``."""
    t0 = time.perf_counter()
    say = progress or (lambda _msg: None)
    say("training")
    est, info = train(
        train_dirs,
        datasets_root=datasets_root,
        seed=seed,
        n_estimators=n_estimators,
        n_jobs=n_jobs,
        extra_labels=extra_labels,
    )
    metrics = None
    if eval_dir is not None:
        say("evaluating")
        metrics = evaluate(est, load_dataset(Path(eval_dir)))
        metrics.pop("per_scene", None)
        info["evaluation_dataset"] = {str(eval_dir): dataset_digest(Path(eval_dir))}
    info["metrics"] = metrics
    info.update(extra_fields or {})  # e.g. the retrain job's id: its outcome, atomically
    say("publishing")
    manifest = store.publish(est.to_bytes(), info)
    say(f"published {manifest.version}")
    activated, reason = False, "activation=never"
    if activation == "always":
        store.activate(manifest.version)
        activated, reason = True, "activation=always"
    elif activation == "if_not_worse":
        current = store.active_version()
        old_metrics = store.get_manifest(current).fields.get("metrics") if current else None
        if metrics is None and current is not None:
            reason = "no evaluation set, the active model stays"
        elif not_worse(metrics or {}, old_metrics):
            store.activate(manifest.version)
            activated = True
            reason = "first model" if current is None else f"not worse than {current}"
        else:
            reason = f"worse than the active {current} on the evaluation set; not activated"
    return TrainResult(est, manifest, metrics, activated, reason, time.perf_counter() - t0)


def load_active(store: Any) -> tuple[ErsEstimator, Any]:
    """The active estimator, from bytes whose digest the store has checked."""
    data, manifest = store.load_artifact()
    return ErsEstimator.from_verified_bytes(data), manifest
