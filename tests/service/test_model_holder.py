"""The API's model holder swaps a newly activated model in without making requests wait."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import pytest

from ers.estimate.estimator import ESTIMATOR_FEATURE_VERSION, ErsEstimator, migrate_artifact
from model_store import ModelStore
from service.model_holder import ModelHolder

OLD = Path(__file__).resolve().parents[1] / "data" / "model-format2.npz"
FIELDS = {"feature_set_version": ESTIMATOR_FEATURE_VERSION}


@pytest.fixture
def store(tmp_path: Path) -> ModelStore:
    store = ModelStore(tmp_path / "models")
    data = migrate_artifact(OLD.read_bytes(), ESTIMATOR_FEATURE_VERSION)
    store.publish(data, FIELDS, activate=True)
    store.publish(data, FIELDS)
    return store


def test_a_new_model_loads_in_the_background_while_the_old_one_serves(
    store: ModelStore, monkeypatch: pytest.MonkeyPatch
) -> None:
    holder = ModelHolder(store, check_interval_s=0.0)
    holder.refresh(force=True)  # the first model: loaded in the calling thread
    first = holder.current().manifest.version
    second = next(m.version for m in store.list_versions() if m.version != first)

    release = threading.Event()
    real = ErsEstimator.from_verified_bytes

    def slow_load(data: bytes) -> Any:
        assert release.wait(30.0)
        return real(data)

    monkeypatch.setattr(ErsEstimator, "from_verified_bytes", staticmethod(slow_load))
    store.activate(second)
    t0 = time.perf_counter()
    served = [holder.current().manifest.version for _ in range(50)]
    assert time.perf_counter() - t0 < 1.0, "requests did not wait for the load"
    assert set(served) == {first}
    release.set()
    assert holder.wait_loaded(30.0)
    assert holder.current().manifest.version == second


def test_a_model_that_fails_to_load_leaves_the_old_one_serving(store: ModelStore) -> None:
    holder = ModelHolder(store, check_interval_s=0.0)
    holder.refresh(force=True)
    first = holder.current().manifest.version
    bad = store.publish(OLD.read_bytes(), FIELDS)  # format 2: refused on load
    store.activate(bad.version)
    holder.current()
    assert holder.wait_loaded(30.0)
    assert holder.current().manifest.version == first
    assert holder.last_error is not None and "ers models migrate" in holder.last_error


def test_switching_back_to_a_recent_model_reuses_it_without_loading(
    store: ModelStore, monkeypatch: pytest.MonkeyPatch
) -> None:
    holder = ModelHolder(store, check_interval_s=0.0)
    holder.refresh(force=True)
    first = holder.current()
    second_version = next(
        m.version for m in store.list_versions() if m.version != first.manifest.version
    )
    store.activate(second_version)
    holder.refresh(force=True)
    second = holder.current()
    assert second.manifest.version == second_version

    loads: list[bytes] = []
    real = ErsEstimator.from_verified_bytes

    def counting_load(data: bytes) -> Any:
        loads.append(data)
        return real(data)

    monkeypatch.setattr(ErsEstimator, "from_verified_bytes", staticmethod(counting_load))
    store.rollback()  # back to the first: the object that served before, no load
    holder.refresh(force=True)
    assert holder.current() is first
    store.activate(second_version)
    holder.refresh(force=True)
    assert holder.current() is second
    assert loads == []
