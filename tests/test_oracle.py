"""The oracle of the exact labeller is itself tested: it finds what a weak labeller
misses, and finds nothing false in what the labeller counts."""

from __future__ import annotations

import pytest

from ers.exact import ExactLabeller, PlannerConfig, merge_partials
from ers.exact.oracle import OracleConfig, audit
from ers.scene import Grid
from ers.scene.generator import random_scene

#: 3 x 3 cells at 0.35-0.65 m from the target, where clutter matters.
GRID = Grid(x_min=0.3, x_max=0.7, y_min=-0.2, y_max=0.2, nx=3, ny=3)
#: A short oracle (the bench runs the long one).
SHORT = OracleConfig(
    rolls=48,
    ik_seeds=8,
    max_goals=48,
    rrt_iterations=1500,
    rrt_seeds=1,
    other_iterations=300,
    fp_cells=2,
)


def _audit(config: PlannerConfig, seed: int) -> tuple[object, int]:
    scene = random_scene(6, seed).with_grid(GRID)
    with ExactLabeller(config, processes=1) as lab:
        part = lab.label_rows(scene, range(GRID.ny))
        # the normaliser of the default grid does not matter for the miss rate
        label = merge_partials(scene, [part], config=config, normaliser=14)
        return audit(scene, label, lab, config=SHORT), label.provenance["stats"]["cells"]


@pytest.mark.slow
def test_the_oracle_finds_what_a_weak_labeller_misses() -> None:
    weak = PlannerConfig(rolls=2, ik_seeds=1, max_goals=1, repair_rolls=0, path_repairs=0)
    found = checked = 0
    for seed in (5101, 5102, 5103):
        report, cells = _audit(weak, seed)
        assert cells == GRID.nx * GRID.ny
        assert report.found <= report.checked <= report.candidates  # type: ignore[attr-defined]
        assert report.false_positives == 0  # type: ignore[attr-defined]
        found += report.found  # type: ignore[attr-defined]
        checked += report.checked  # type: ignore[attr-defined]
    assert checked > 0 and found > 0, "the oracle found nothing a 1-goal labeller missed"


@pytest.mark.slow
def test_the_labeller_leaves_the_oracle_little_to_find() -> None:
    report, _ = _audit(PlannerConfig(), 5101)
    assert report.false_positives == 0  # type: ignore[attr-defined]
    assert report.fp_paths_checked > 0  # type: ignore[attr-defined]
    assert report.miss_rate <= 0.05  # type: ignore[attr-defined]
