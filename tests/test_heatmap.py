"""The fast heatmap renderer (ers.heatmap): colours, geometry, errors, no shared state."""

from __future__ import annotations

import io
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
import pytest
from PIL import Image

from ers.errors import SceneError
from ers.heatmap import MAP_PX, MARGIN_L, MARGIN_T, colour_table, colourise, render_png
from ers.scene import Grid, Obstacle, Scene, Table


def _doc(nx: int = 20, ny: int = 20, *, table: bool = False) -> tuple[dict[str, Any], Scene]:
    grid = Grid(nx=nx, ny=ny)
    scene = Scene(
        obstacles=[Obstacle(center=(0.5, 0.5, 0.1), size=(0.1, 0.2, 0.2), yaw=0.3)],
        table=Table(center=(0.0, 0.6), size=(0.8, 0.6)) if table else None,
        grid=grid,
    )
    pts = grid.points()
    x = pts[0, :, 0].tolist()
    y = pts[:, 0, 1].tolist()
    ers = np.linspace(0.0, 1.0, nx * ny).reshape(ny, nx)
    return {"x": x, "y": y, "ers": ers.tolist(), "scene": scene.to_json_dict()}, scene


def _image(png: bytes) -> np.ndarray:
    img = Image.open(io.BytesIO(png))
    assert img.format == "PNG"
    return np.asarray(img.convert("RGB"))


def test_colour_table_is_matplotlib_viridis() -> None:
    from matplotlib import colormaps

    lut = colour_table().astype(float)
    ref = colormaps["viridis"].resampled(len(lut))(np.arange(len(lut)))[:, :3] * 255.0
    assert np.max(np.abs(lut - ref)) <= 3.0


def test_cannot_stand_cells_differ_from_ers_zero() -> None:
    doc, scene = _doc(table=True)
    doc["ers"] = np.zeros((20, 20)).tolist()
    rgb = _image(render_png(doc))
    cell = MAP_PX // 20
    pts = scene.grid.points()

    def at(iy: int, ix: int) -> tuple[int, ...]:
        return tuple(rgb[MARGIN_T + (19 - iy) * cell + 2, MARGIN_L + ix * cell + 2])

    on_table = scene.table is not None and scene.table.contains(pts[16, 10])[0]
    assert on_table
    zero = tuple(int(v) for v in colourise(0.0))
    assert at(0, 0) == zero  # reachable-but-zero: viridis' dark violet
    grey = at(16, 10)
    assert grey != zero and grey[0] == grey[1] == grey[2] and grey[0] > 180


def test_verified_candidates_keep_out_and_allowed_region_are_drawn() -> None:
    doc, scene = _doc()
    keep = [[-0.9, -0.9], [-0.5, -0.9], [-0.5, -0.5], [-0.9, -0.5]]
    region = [[-1.0, -1.0], [0.0, -1.0], [0.0, 0.0], [-1.0, 0.0]]
    doc["scene"] = {**scene.to_json_dict(), "keep_out": [keep], "allowed_region": region}
    x, y = doc["x"], doc["y"]
    doc["candidates"] = [{"x": x[15], "y": y[15]}, {"x": x[12], "y": y[3]}]
    doc["verified"] = [{"x": x[15], "y": y[15], "ers_exact": 0.71}]
    plain, drawn = _image(render_png(_doc()[0])), _image(render_png(doc))
    cell = MAP_PX // 20

    def centre(iy: int, ix: int) -> tuple[int, int]:
        return MARGIN_T + (19 - iy) * cell + cell // 2, MARGIN_L + ix * cell + cell // 2

    v, u = centre(15, 15)
    assert tuple(drawn[v, u]) == (255, 255, 255)  # filled: verified
    v, u = centre(3, 12)
    assert tuple(drawn[v, u]) == tuple(plain[v, u])  # hollow: the cell shows through
    # the keep-out cells are light grey, the allowed region's outline is drawn
    v, u = centre(2, 2)
    assert drawn[v, u][0] == drawn[v, u][1] == drawn[v, u][2] > 180
    assert np.any(drawn != plain)


def test_cells_have_their_colour_and_y_is_up() -> None:
    doc, _ = _doc(table=True)
    rgb = _image(render_png(doc, title="t"))
    cell = MAP_PX // 20
    ers = np.asarray(doc["ers"])
    # Bottom-left cell (row 0 = lowest y) is drawn at the bottom of the map.
    for iy, ix in ((0, 0), (19, 19), (10, 3)):
        u = MARGIN_L + ix * cell + 2
        v = MARGIN_T + (19 - iy) * cell + 2
        assert tuple(rgb[v, u]) == tuple(colourise(ers[iy, ix]))


def test_star_marks_the_given_best_cell() -> None:
    doc, _ = _doc()
    doc["best"] = {"x": doc["x"][2], "y": doc["y"][2], "ers": 0.5}
    rgb = _image(render_png(doc))
    cell = MAP_PX // 20
    u = MARGIN_L + 2 * cell + cell // 2
    v = MARGIN_T + 17 * cell + cell // 2
    assert tuple(rgb[v, u]) == (255, 255, 255)


def test_large_grid_and_concurrent_calls_give_identical_bytes() -> None:
    doc, scene = _doc(100, 100)
    with ThreadPoolExecutor(4) as pool:
        outs = list(pool.map(lambda _: render_png(doc, scene=scene), range(8)))
    assert len(set(outs)) == 1
    h, w, _ = _image(outs[0]).shape
    assert w > MAP_PX and h > MAP_PX


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"ers": [[0.5]]}, "rows of"),
        ({"x": []}, "non-empty"),
        ({"ers": "nan"}, "rows of"),
    ],
)
def test_bad_documents_are_refused(change: dict[str, Any], message: str) -> None:
    doc, _ = _doc(3, 3)
    doc.update(change)
    with pytest.raises(SceneError, match=message):
        render_png(doc)


def test_non_finite_values_are_refused() -> None:
    doc, _ = _doc(3, 3)
    doc["ers"][1][1] = float("nan")
    with pytest.raises(SceneError, match="non-finite"):
        render_png(doc)
