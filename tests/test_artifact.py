"""The model artifact (format 3): the compact forest's arrays, loaded with numpy alone;
format-2 artifacts (scikit-learn tree state, from before) refused or migrated."""

from __future__ import annotations

import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ers.estimate.estimator import (
    ESTIMATOR_FEATURE_VERSION,
    MODEL_FORMAT,
    ErsEstimator,
    ModelError,
    artifact_format,
    migrate_artifact,
)
from ers.scene.generator import random_scene
from ers_cli.main import main
from model_store import ModelStore

DATA = Path(__file__).parent / "data"
#: Written by the code of commit 88e08d4 (format 2): 6 trees, base features + free_ers,
#: trained on eval scenes 0-3; the .npy holds its estimate (ers, std) of random_scene(4, 77).
OLD = DATA / "model-format2.npz"
OLD_ESTIMATE = DATA / "model-format2-estimate.npy"


def _rewrite(data: bytes, change: dict[str, object] | None = None, **arrays: object) -> bytes:
    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        out = {k: z[k] for k in z.files}
    header = json.loads(bytes(out["header"]).decode())
    header.update(change or {})
    out["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    out.update(arrays)
    buf = io.BytesIO()
    np.savez_compressed(buf, **out)  # type: ignore[arg-type]
    return buf.getvalue()


def test_an_old_artifact_is_refused_with_the_command_that_converts_it() -> None:
    data = OLD.read_bytes()
    assert artifact_format(data) == 2
    with pytest.raises(ModelError, match="ers models migrate"):
        ErsEstimator.from_verified_bytes(data)


def test_migration_keeps_every_estimate_identical() -> None:
    new = migrate_artifact(OLD.read_bytes(), ESTIMATOR_FEATURE_VERSION)
    assert artifact_format(new) == MODEL_FORMAT
    est = ErsEstimator.from_verified_bytes(new)
    e = est.estimate(random_scene(4, 77))
    want = np.load(OLD_ESTIMATE)
    np.testing.assert_array_equal(e.ers, want[0])
    np.testing.assert_array_equal(e.std, want[1])
    # and the artifact round-trips unchanged through to_bytes
    again = ErsEstimator.from_verified_bytes(est.to_bytes()).estimate(random_scene(4, 77))
    np.testing.assert_array_equal(again.ers, want[0])


def test_migration_refuses_another_feature_set() -> None:
    with pytest.raises(ModelError, match="retrain"):
        migrate_artifact(OLD.read_bytes(), "0+old")


def test_serving_loads_a_model_without_scikit_learn(tmp_path: Path) -> None:
    path = tmp_path / "m.npz"
    path.write_bytes(migrate_artifact(OLD.read_bytes(), ESTIMATOR_FEATURE_VERSION))
    code = (
        "import sys; from pathlib import Path\n"
        "from ers.estimate.estimator import ErsEstimator\n"
        "from ers.estimate.document import estimate_document\n"
        "from ers.scene.generator import random_scene\n"
        f"est = ErsEstimator.from_verified_bytes(Path({str(path)!r}).read_bytes())\n"
        "doc = estimate_document(est, random_scene(3, 5))\n"
        "assert len(doc['ers']) == 20\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('sklearn', 'joblib')))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize(
    ("arrays", "message"),
    [
        ({"forest_left": "backwards"}, "backwards"),
        ({"forest_feature": "out of range"}, "feature outside"),
        ({"forest_threshold": "float64"}, "expected float32"),
        ({"forest_value": "nan"}, "not finite"),
    ],
)
def test_malformed_forests_are_refused(arrays: dict[str, str], message: str) -> None:
    good = migrate_artifact(OLD.read_bytes(), ESTIMATOR_FEATURE_VERSION)
    with np.load(io.BytesIO(good), allow_pickle=False) as z:
        left, feature = z["forest_left"].copy(), z["forest_feature"].copy()
        threshold, value = z["forest_threshold"].copy(), z["forest_value"].copy()
    internal = np.flatnonzero(left >= 0)
    bad: dict[str, object] = {}
    if "forest_left" in arrays:
        left[internal[3]] = internal[3]  # a node that points at itself never ends
        bad["forest_left"] = left
    if "forest_feature" in arrays:
        feature[internal[0]] = 99
        bad["forest_feature"] = feature
    if "forest_threshold" in arrays:
        bad["forest_threshold"] = threshold.astype(np.float64)
    if "forest_value" in arrays:
        value[left < 0] = np.nan
        bad["forest_value"] = value
    with pytest.raises(ModelError, match=message):
        ErsEstimator.from_verified_bytes(_rewrite(good, **bad))


def test_a_model_of_another_feature_set_is_refused() -> None:
    good = migrate_artifact(OLD.read_bytes(), ESTIMATOR_FEATURE_VERSION)
    with pytest.raises(ModelError, match="feature set"):
        ErsEstimator.from_verified_bytes(_rewrite(good, {"feature_set_version": "0"}))


def test_models_migrate_publishes_converted_copies(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    store = ModelStore(tmp_path / "models")
    fields = {"feature_set_version": ESTIMATOR_FEATURE_VERSION, "training_scenes": 4}
    old = store.publish(OLD.read_bytes(), fields, activate=True)
    assert main(["models", "migrate", "--store", str(tmp_path / "models")]) == 0
    out = capsys.readouterr().out
    assert f"{old.version} -> " in out and "now active" in out
    active = store.active_version()
    assert active != old.version
    data, manifest = store.load_artifact()
    assert manifest.fields["migrated_from"] == old.version
    assert manifest.fields["training_scenes"] == 4
    ErsEstimator.from_verified_bytes(data)
    # the old version is kept, byte for byte; a second run converts nothing
    assert store.load_artifact(old.version)[0] == OLD.read_bytes()
    assert main(["models", "migrate", "--store", str(tmp_path / "models")]) == 0
    assert "migrated 0, already current 2, refused 0" in capsys.readouterr().out
    assert store.active_version() == active
