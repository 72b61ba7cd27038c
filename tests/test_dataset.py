"""Dataset generation: resumable, never rewrites a finished scene, disjoint seeds."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ers.errors import SceneError
from ers.learn.datasets import (
    dataset_digest,
    generate,
    iter_dataset,
    load_dataset,
    scene_file,
    scene_spec,
)
from ers.scene import Grid

GRID = Grid(x_min=0.3, x_max=0.7, y_min=-0.2, y_max=0.2, nx=2, ny=2)


def test_obstacle_counts_spread_evenly_and_seeds_are_disjoint() -> None:
    counts = [scene_spec(1, i)[0] for i in range(90)]
    assert all(counts.count(n) == 10 for n in range(1, 10))
    train = {scene_spec(1, i)[1] for i in range(100)}
    evals = {scene_spec(2, i)[1] for i in range(90)}
    assert not train & evals


def test_generate_is_resumable_and_never_rewrites(tmp_path: Path) -> None:
    out = tmp_path / "ds"
    first = generate(2, 3, out, processes=1, grid=GRID)
    assert (first.written, first.skipped) == (2, 0)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    # a killed run leaves at most a temporary file and a missing or partial scene
    (out / ".scene-0002.json.123.tmp").write_text("{partial")
    scene_file(out, 2).write_text('{"scene": {"obst')
    again = generate(3, 3, out, processes=1, grid=GRID)
    assert (again.written, again.skipped) == (1, 2)
    for name, data in before.items():
        assert (out / name).read_bytes() == data
    assert not list(out.glob("*.tmp"))
    docs = [doc for _, doc in iter_dataset(out)]
    assert [d["index"] for d in docs] == [0, 1, 2]
    assert [d["obstacle_count"] for d in docs] == [1, 2, 3]
    assert len(load_dataset(out)) == 3
    assert len(dataset_digest(out)) == 64
    json.loads(scene_file(out, 2).read_text())


def test_generate_rejects_bad_arguments(tmp_path: Path) -> None:
    with pytest.raises(SceneError, match="scenes"):
        generate(0, 1, tmp_path)
    with pytest.raises(SceneError, match="seed"):
        generate(1, -1, tmp_path)
    with pytest.raises(SceneError, match="no such dataset"):
        list(iter_dataset(tmp_path / "missing"))


@pytest.mark.slow
@pytest.mark.parametrize("index", [2, 6, 8])
def test_committed_labels_are_reproduced_byte_for_byte(index: int) -> None:
    """Relabelling a committed training scene (one row, with the configuration recorded in
    its provenance) gives the same bytes: the house move and the new labeller version
    changed no answer of the same configuration."""

    from ers.exact import LABELLER_VERSION, ExactLabeller, PlannerConfig
    from ers.scene import Scene

    path = Path(__file__).resolve().parents[1] / "datasets" / "train" / f"scene-{index:04d}.json"
    doc = json.loads(path.read_text())
    assert doc["provenance"]["labeller_version"] == LABELLER_VERSION, (
        f"{path.name} is from labeller {doc['provenance']['labeller_version']}; relabel it"
    )
    config = PlannerConfig.from_dict(doc["provenance"]["budget"])
    row = 2  # a row at the edge of reach: 8 cells within reach of the empty scene
    with ExactLabeller(config, processes=1) as lab:
        part = lab.label_rows(Scene.model_validate(doc["scene"]), [row])
    assert json.dumps(part.cdgt[0]) == json.dumps(doc["cdgt"][row])
    assert json.dumps(part.mask[0]) == json.dumps(doc["mask"][row])
    assert sum(part.cdgt[0]) > 0, "the row checks something reachable"


@pytest.mark.slow
def test_generate_upgrades_a_label_without_the_rescue(tmp_path: Path) -> None:
    """A scene labelled without the cell rescue is upgraded by the rescue alone, to the
    same label as a scene labelled from scratch; --full relabels it instead."""
    from ers.exact import PlannerConfig

    old, fresh = tmp_path / "old", tmp_path / "fresh"
    generate(2, 3, old, processes=1, grid=GRID, config=PlannerConfig(rescue_rolls=0))
    up = generate(2, 3, old, processes=1, grid=GRID)
    assert (up.written, up.skipped, up.rescued) == (2, 0, 2)
    assert generate(2, 3, fresh, processes=1, grid=GRID).rescued == 0
    for i in range(2):
        a = json.loads(scene_file(old, i).read_text())
        b = json.loads(scene_file(fresh, i).read_text())
        assert (a["mask"], a["cdgt"], a["ers"]) == (b["mask"], b["cdgt"], b["ers"])
        assert "rescued_from" in a["provenance"] and "rescued_from" not in b["provenance"]
    generate(1, 3, tmp_path / "full", processes=1, grid=GRID, config=PlannerConfig(rescue_rolls=0))
    again = generate(1, 3, tmp_path / "full", processes=1, grid=GRID, rescue_older=False)
    assert (again.written, again.rescued) == (1, 0)
