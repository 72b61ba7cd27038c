"""The exact labeller's facade: :class:`ExactLabeller` labels scenes, rows of scenes
and a few cells over local processes, keeping the empty-scene bound and the normaliser.

Its rooms: ``cell`` (one cell's tiers and rescue), ``batch`` (cells in this process),
``bound`` (the empty-scene bound's cache and priming), ``pool`` (tasks and processes),
``label`` (documents and the merge), ``upgrade`` (labeller 4 labels by the rescue alone).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ers.errors import PlanningError, SceneError
from ers.exact import upgrade
from ers.exact.batch import CellLabels, verify_cells
from ers.exact.bound import (
    bound_context,
    bound_key,
    empty_scene,
    is_bound_label,
    prime_from_label,
    read_bound,
    read_normaliser,
    write_normaliser,
)
from ers.exact.capability import goals_cached
from ers.exact.cell import Cell, cell_xy
from ers.exact.config import LabelOptions, PlannerConfig
from ers.exact.label import (
    LabelResult,
    PartialLabel,
    combine_headings,
    heading_scenes,
    merge_partials,
)
from ers.exact.pool import CellPool, ProgressFn, TaskMode, default_processes
from ers.robot.home import check_home
from ers.scene import Grid, Scene, Target

logger = logging.getLogger(__name__)

IntArray = npt.NDArray[np.int64]


class ExactLabeller:
    """Labels scenes exactly, over ``processes`` local processes (a spawn pool, made lazily).

    Use as a context manager so that the pool is shut down::

        with ExactLabeller(processes=2) as lab:
            result = lab.label(scene)
    """

    def __init__(
        self,
        config: PlannerConfig | None = None,
        *,
        processes: int | None = None,
        progress: ProgressFn | None = None,
        cells_per_task: int = 4,
        empty_label_file: Path | None = None,
        options: LabelOptions | None = None,
    ) -> None:
        self.config = config or PlannerConfig()
        #: how fast, never what: passed to every process, in no key or provenance
        self.options = options or LabelOptions()
        #: A committed empty-scene label (``datasets/empty/scene-0000.json``): the first
        #: time a cell's bound is not cached, the bound is primed from it (when it was
        #: made with this configuration) instead of planned with the strongest search.
        #: Default: the one :mod:`ers.settings` names (``ERS_DATASETS_DIR``'s, else the
        #: checkout's).
        if empty_label_file is None:
            from ers.settings import default_empty_label

            empty_label_file = default_empty_label()
        self.empty_label_file = empty_label_file
        self._primed = False
        self.processes = default_processes() if processes is None else int(processes)
        if not 1 <= self.processes <= 256:
            raise PlanningError(f"processes must be 1..256, got {self.processes}")
        self._pool = CellPool(self.processes, cells_per_task, progress)

    def __enter__(self) -> ExactLabeller:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._pool.close()

    def run(
        self,
        mode: TaskMode,
        scene: Scene,
        cells: Sequence[Cell],
        bound: dict[Cell, int] | None,
        stage: str,
        *,
        cells_per_task: int | None = None,
    ) -> CellLabels:
        """Cells of ``scene`` in ``mode`` over the pool (this labeller's configuration
        and options)."""
        return self._pool.run(
            mode,
            scene,
            cells,
            bound,
            stage,
            config=self.config,
            options=self.options,
            cells_per_task=cells_per_task,
        )

    # ------------------------------------------------------------------ the bound
    def cached_bound(
        self,
        target: Target,
        base_z: float,
        grid: Grid,
        cells: Sequence[Cell],
        context: Scene | None = None,
    ) -> dict[Cell, int]:
        """The empty-scene mask of those ``cells`` whose bound is cached (after priming
        from :attr:`empty_label_file`, once, when some are not); plans nothing.
        ``context``: a scene whose slab table and wheelchair the empty scene keeps
        (:func:`ers.exact.bound.bound_context`; None: the paper's setting)."""
        ctx = None if context is None else bound_context(context)
        key = bound_key(target, base_z, self.config, ctx)
        pts = grid.points()

        def read() -> dict[Cell, int]:
            found = {(iy, ix): read_bound(key, cell_xy(grid, iy, ix, pts)) for iy, ix in cells}
            return {c: m for c, m in found.items() if m is not None}

        out = read()
        if len(out) < len(cells) and self.empty_label_file is not None and not self._primed:
            self._primed = True
            if self.prime_bound_file(self.empty_label_file):
                out = read()
        return out

    def bound(
        self,
        target: Target,
        base_z: float,
        grid: Grid,
        cells: Sequence[Cell],
        context: Scene | None = None,
    ) -> dict[Cell, int]:
        """The empty-scene mask of each cell (cached per cell; missing cells are planned
        with the strongest search, over the pool); ``context`` as in :meth:`cached_bound`."""
        if context is not None and len(heading_scenes(context)) > 1:
            raise PlanningError(
                "the empty-scene bound is per heading: give a scene with one heading "
                "(ers.exact.label.heading_scenes splits a list)"
            )
        out = self.cached_bound(target, base_z, grid, cells, context)
        missing = [c for c in cells if c not in out]
        if missing:
            if context is None:
                scene = Scene(target=target, obstacles=[], table=None, base_z=base_z, grid=grid)
            else:
                scene = empty_scene(context, grid)
            res = self.run(TaskMode.BOUND, scene, missing, None, "empty scene")
            out.update(zip(res.cells, res.mask, strict=True))
        return out

    def warm_goals(
        self, target: Target, base_z: float, grid: Grid | None = None
    ) -> tuple[int, int]:
        """Solve and cache the grasp goals of every cell of ``grid`` (default: the default
        grid) where the empty scene reaches something (its bound is not 0), over the
        pool, so that later labels and verifications of any scene on that grid start
        planning at once (a cell's goals take seconds of IK; labelling one scene solves
        only the cells its obstacles leave free). Returns (cells solved now, cells that
        were cached already); progress stage "grasp goals"."""
        grid = grid or Grid()
        pts = grid.points()
        cells = [(iy, ix) for iy in range(grid.ny) for ix in range(grid.nx)]
        bound = self.bound(target, base_z, grid, cells)
        # the cells that reach most first: they are the ones estimates recommend, so a
        # verification on a new machine finds its candidates' goals solved soonest
        wanted = sorted((c for c in cells if bound[c]), key=lambda c: -int(bound[c]).bit_count())
        missing = [
            c
            for c in wanted
            if not goals_cached(target, base_z, cell_xy(grid, *c, pts), self.config)
        ]
        if missing:
            scene = Scene(target=target, obstacles=[], table=None, base_z=base_z, grid=grid)
            # seconds each: spread them one cell per task
            self.run(TaskMode.GOALS, scene, missing, None, "grasp goals", cells_per_task=1)
        return len(missing), len(wanted) - len(missing)

    def free_label(
        self, target: Target, base_z: float, grid: Grid, context: Scene | None = None
    ) -> tuple[IntArray, IntArray]:
        """CDGT and mask (ny, nx) of the empty scene on ``grid`` (the bound)."""
        cells = [(iy, ix) for iy in range(grid.ny) for ix in range(grid.nx)]
        bound = self.bound(target, base_z, grid, cells, context)
        mask = np.zeros((grid.ny, grid.nx), dtype=np.int64)
        for (iy, ix), m in bound.items():
            mask[iy, ix] = m
        cdgt = np.vectorize(lambda v: int(v).bit_count(), otypes=[np.int64])(mask)
        return cdgt, mask

    def normaliser(self, target: Target, base_z: float, context: Scene | None = None) -> int:
        """max CDGT of the empty scene over the default grid (DESIGN section 2); with a
        list of headings, the largest over them."""
        if context is not None and len(heading_scenes(context)) > 1:
            return max(self.normaliser(target, base_z, one) for one in heading_scenes(context))
        ctx = None if context is None else bound_context(context)
        key = bound_key(target, base_z, self.config, ctx)
        cached = read_normaliser(key)
        if cached is not None:
            return cached
        cdgt, _ = self.free_label(target, base_z, Grid(), context)
        value = int(cdgt.max())
        write_normaliser(key, value)
        return value

    def empty_label(self, target: Target, base_z: float, grid: Grid | None = None) -> LabelResult:
        """The label of the scene without obstacles: the bound itself."""
        grid = grid or Grid()
        t0 = time.perf_counter()
        scene = Scene(target=target, obstacles=[], table=None, base_z=base_z, grid=grid)
        return self.label(scene, _t0=t0)

    def prime_bound(self, label: LabelResult) -> int:
        """Store the bound of every cell of an empty-scene label made with this
        configuration (e.g. the committed ``datasets/empty``); returns the cells stored,
        0 when the label does not match (another version, configuration or scene)."""
        return prime_from_label(label.scene, label.mask, label.provenance, self.config)

    def is_bound_label(self, label: LabelResult) -> bool:
        """Whether ``label`` is the empty-scene bound this labeller would make (so that
        it can stand for it and prime its cache)."""
        return is_bound_label(label.scene, label.provenance, self.config)

    def prime_bound_file(self, path: Path) -> int:
        """:meth:`prime_bound` from a label file; 0 (and a warning when it exists but
        cannot be read) when there is nothing to prime from."""
        try:
            label = LabelResult.from_json(json.loads(Path(path).read_text()))
        except FileNotFoundError:
            return 0
        except (OSError, ValueError, KeyError, TypeError) as e:
            logger.warning("empty-scene label %s not used to prime the bound: %s", path, e)
            return 0
        return self.prime_bound(label)

    # ------------------------------------------------------------------ labelling
    def verify(
        self,
        scene: Scene,
        cells: Sequence[Cell],
        *,
        with_paths: bool = False,
        deadline: float | None = None,
    ) -> tuple[list[dict[str, Any]], int]:
        """:func:`verify_cells` of ``cells`` in this process (the bound from the cache)
        and the normaliser, so ``cdgt / normaliser`` is each cell's exact ERS. With a
        list of wheelchair headings each cell's entry is its best heading's, with
        ``heading`` (rad) added."""
        singles = heading_scenes(scene)
        best: list[dict[str, Any]] = []
        for one in singles:
            bound = self.bound(one.target, one.base_z, one.grid, list(cells), one)
            entries = verify_cells(
                one,
                list(cells),
                config=self.config,
                bound=bound,
                with_paths=with_paths,
                deadline=deadline,
            )
            if len(singles) > 1:
                chair = one.wheelchair
                assert chair is not None and isinstance(chair.heading, list)
                for e in entries:
                    e["heading"] = float(chair.heading[0])
            for n, e in enumerate(entries):
                if n >= len(best):
                    best.append(e)
                elif e["cdgt"] > best[n]["cdgt"]:
                    best[n] = e
        return best, self.normaliser(scene.target, scene.base_z, scene)

    def label_rows(self, scene: Scene, rows: Sequence[int]) -> PartialLabel:
        """Label the given rows of ``scene.grid`` (any subset, any order)."""
        t0 = time.perf_counter()
        grid = scene.grid
        rows = sorted(set(int(r) for r in rows))
        if any(not 0 <= r < grid.ny for r in rows):
            raise SceneError(f"rows must be within 0..{grid.ny - 1}, got {rows}")
        check_home(scene)
        singles = heading_scenes(scene)
        if len(singles) > 1:
            return combine_headings([self.label_rows(one, rows) for one in singles])
        cells = [(iy, ix) for iy in rows for ix in range(grid.nx)]
        bound = self.bound(scene.target, scene.base_z, grid, cells, scene)
        res = self.run(TaskMode.SCENE, scene, cells, bound, "scene")
        cdgt = np.zeros((grid.ny, grid.nx), dtype=np.int64)
        mask = np.zeros((grid.ny, grid.nx), dtype=np.int64)
        for (iy, ix), c, m in zip(res.cells, res.cdgt, res.mask, strict=True):
            cdgt[iy, ix] = c
            mask[iy, ix] = m
        return PartialLabel(
            rows=rows,
            cdgt=[cdgt[r].tolist() for r in rows],
            mask=[mask[r].tolist() for r in rows],
            stats=dataclasses.asdict(res.stats),
            seconds=time.perf_counter() - t0,
        )

    def merge(self, scene: Scene, parts: Sequence[PartialLabel]) -> LabelResult:
        return merge_partials(
            scene,
            parts,
            config=self.config,
            normaliser=self.normaliser(scene.target, scene.base_z, scene),
        )

    def rescuable(self, label: LabelResult) -> str | None:
        """Why :meth:`rescue` cannot upgrade ``label``, or None (:mod:`ers.exact.upgrade`)."""
        return upgrade.rescuable(self, label)

    def rescue(self, label: LabelResult) -> LabelResult:
        """``label`` upgraded by the rescue of its 0 cells (:mod:`ers.exact.upgrade`)."""
        return upgrade.rescue(self, label)

    def label(self, scene: Scene, *, _t0: float | None = None) -> LabelResult:
        """The whole grid of ``scene``."""
        t0 = time.perf_counter() if _t0 is None else _t0
        norm = self.normaliser(scene.target, scene.base_z, scene)
        part = self.label_rows(scene, range(scene.grid.ny))
        res = merge_partials(scene, [part], config=self.config, normaliser=norm)
        res.provenance["seconds"] = round(time.perf_counter() - t0, 3)
        res.provenance["processes"] = self.processes
        return res
