"""Heatmap pictures of ERS grids, like the paper's Fig. 1 and Fig. 4.

Works on label documents (the JSON of ``ers label``) and on anything with the same
``x``, ``y``, ``ers`` and ``scene`` keys (estimates too). Uses matplotlib's Agg backend, so
it needs no display.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from ers.errors import SceneError
from ers.scene import Scene


def load_label(path: Path, *, scene: dict[str, Any] | None = None) -> dict[str, Any]:
    """Read a label (or estimate) JSON file, checking the keys the plot needs.

    ``scene`` (a scene as JSON) fills in the scene of a document without one, such as
    an estimate saved from the API; a document's own scene wins."""
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise SceneError(f"{path}: no such file") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise SceneError(f"{path}: not readable JSON ({exc})") from None
    if isinstance(data, dict) and "scene" not in data and scene is not None:
        data["scene"] = scene
    if isinstance(data, dict) and "scene" not in data and "ers" in data:
        raise SceneError(
            f"{path}: an estimate without its scene; give the scene with --scene FILE "
            "(files written by `ers estimate` carry it)"
        )
    _check_label(data, str(path))
    return dict(data)


def _check_label(data: Any, where: str) -> None:
    if not isinstance(data, dict):
        raise SceneError(f"{where}: expected a JSON object with x, y, ers and scene")
    for key in ("x", "y", "ers", "scene"):
        if key not in data:
            raise SceneError(f"{where}: missing field {key!r}")
    ers = np.asarray(data["ers"], dtype=np.float64)
    if ers.ndim != 2 or ers.shape != (len(data["y"]), len(data["x"])):
        raise SceneError(f"{where}: field 'ers' must be len(y) rows of len(x) values")
    if not np.all(np.isfinite(ers)):
        raise SceneError(f"{where}: field 'ers' holds non-finite values")


def draw_scene(ax: Any, scene: Scene) -> None:
    """Target, obstacle footprints and table outline in plan view."""
    from matplotlib.patches import Circle, Polygon

    if scene.table is not None:
        from ers.scene.geometry import rect_corners

        t = scene.table
        corners = rect_corners(np.asarray(t.center), np.asarray(t.size), t.yaw)
        ax.add_patch(
            Polygon(
                corners, closed=True, fill=False, hatch="//", edgecolor="0.3", lw=1.0, label="table"
            )
        )
    for n, ob in enumerate(scene.obstacles):
        ax.add_patch(
            Polygon(
                ob.footprint(),
                closed=True,
                facecolor="0.55",
                edgecolor="black",
                lw=1.0,
                alpha=0.9,
                label="obstacles" if n == 0 else None,
            )
        )
    ax.add_patch(
        Circle(
            (0.0, 0.0),
            scene.target.radius,
            facecolor="white",
            edgecolor="black",
            lw=1.5,
            label="target",
        )
    )


def _imshow_ers(ax: Any, val: Any, extent: tuple[float, float, float, float]) -> Any:
    """ERS values as cells, viridis (perceptually uniform, dark violet 0 to yellow 1), y up."""
    return ax.imshow(
        val,
        origin="lower",
        extent=extent,
        cmap="viridis",
        vmin=0.0,
        vmax=1.0,
        interpolation="nearest",
    )


def _draw_cannot_stand(
    ax: Any, scene: Scene, x: Any, y: Any, extent: tuple[float, float, float, float]
) -> None:
    """Cells where the base cannot stand in light grey (not ERS 0's dark violet), and
    the keep-out (black) and allowed (dashed) regions."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Polygon

    from ers.scene.masks import zero_cells

    gx, gy = np.meshgrid(x, y, indexing="xy")
    blocked = zero_cells(scene, np.stack([gx, gy], axis=-1)).astype(float)
    ax.imshow(
        np.ma.masked_where(blocked == 0, blocked),
        origin="lower",
        extent=extent,
        cmap=ListedColormap(["0.84"]),
        interpolation="nearest",
    )
    for n, poly in enumerate(scene.keep_out):
        ax.add_patch(
            Polygon(poly, closed=True, fill=False, edgecolor="black", lw=1.5,
                    label="keep-out" if n == 0 else None)
        )  # fmt: skip
    if scene.allowed_region is not None:
        ax.add_patch(
            Polygon(scene.allowed_region, closed=True, fill=False, edgecolor="white", lw=1.5,
                    linestyle="--", label="allowed region")
        )  # fmt: skip


def _draw_candidates(ax: Any, data: dict[str, Any]) -> None:
    """Hollow circles for candidates, filled ones with the exact ERS for verified ones."""
    verified = [v for v in data.get("verified") or () if isinstance(v, dict)]
    done = {(v["x"], v["y"]) for v in verified}
    rest = [c for c in data.get("candidates") or () if (c["x"], c["y"]) not in done]
    if rest:
        ax.scatter([c["x"] for c in rest], [c["y"] for c in rest], s=40,
                   facecolors="none", edgecolors="white", linewidths=1.5,
                   label="candidates (not planned)")  # fmt: skip
    if verified:
        ax.scatter([v["x"] for v in verified], [v["y"] for v in verified], s=40,
                   facecolors="white", edgecolors="black", label="planned exactly")  # fmt: skip
        for v in verified:
            box = {"boxstyle": "round,pad=0.1", "fc": "black", "alpha": 0.6}
            ax.annotate(f"{v['ers_exact']:.2f}", (v["x"], v["y"]), xytext=(5, 5),
                        textcoords="offset points", fontsize=7, color="w", bbox=box)  # fmt: skip


def render(data: dict[str, Any], *, title: str | None = None, value_key: str = "ers") -> bytes:
    """PNG bytes of the heatmap of ``data[value_key]`` with the scene drawn on top."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    _check_label(data, "label")
    scene = Scene.model_validate(data["scene"])
    x = np.asarray(data["x"], dtype=np.float64)
    y = np.asarray(data["y"], dtype=np.float64)
    val = np.asarray(data[value_key], dtype=np.float64)
    dx = (x[1] - x[0]) if len(x) > 1 else scene.grid.x_max - scene.grid.x_min
    dy = (y[1] - y[0]) if len(y) > 1 else scene.grid.y_max - scene.grid.y_min
    extent = (x[0] - dx / 2, x[-1] + dx / 2, y[0] - dy / 2, y[-1] + dy / 2)
    fig, ax = plt.subplots(figsize=(6.4, 5.4), dpi=100)
    try:
        im = _imshow_ers(ax, val, extent)
        draw_scene(ax, scene)
        _draw_cannot_stand(ax, scene, x, y, extent)
        _draw_candidates(ax, data)
        best = data.get("best")
        if isinstance(best, dict):
            verified = bool(best.get("verified"))
            ax.plot(
                [best["x"]],
                [best["y"]],
                marker="*",
                markersize=16,
                color="white",
                markeredgecolor="black",
                linestyle="none",
                label="recommended base (best 3 x 3 neighbourhood"
                + (", verified)" if verified else ")"),
            )
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(title or "Ease of Reach Score")
        fig.colorbar(im, ax=ax, label="ERS")
        ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", bbox_inches="tight")
        return buf.getvalue()
    finally:
        plt.close(fig)


def plot_label(data: dict[str, Any], out: Path, *, title: str | None = None) -> None:
    """Write the heatmap PNG of a label document to ``out``."""
    png = render(data, title=title)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(png)


def render_comparison(label: Any, est: Any, *, title: str | None = None) -> bytes:
    """Exact vs estimated heatmaps and the error types, side by side (paper Figs. 4, 5).

    ``label`` is a :class:`ers.exact.LabelResult`; ``est`` the (ny, nx) estimate.
    Error panel: dots where both are positive, triangles for Type 2 (act > 0, est = 0),
    squares for Type 3 (act = 0, est > 0).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    act = np.asarray(label.ers, dtype=np.float64)
    est = np.asarray(est, dtype=np.float64)
    x = np.asarray(label.x)
    y = np.asarray(label.y)
    dx = x[1] - x[0] if len(x) > 1 else 1.0
    dy = y[1] - y[0] if len(y) > 1 else 1.0
    extent = (x[0] - dx / 2, x[-1] + dx / 2, y[0] - dy / 2, y[-1] + dy / 2)
    fig, axes = plt.subplots(1, 3, figsize=(16, 5.0), dpi=90, layout="constrained")
    try:
        for ax, val, name in ((axes[0], act, "exact ERS"), (axes[1], est, "estimated ERS")):
            im = _imshow_ers(ax, val, extent)
            _draw_cannot_stand(ax, label.scene, x, y, extent)
            draw_scene(ax, label.scene)
            ax.set_title(name)
            ax.set_xlabel("x (m)")
            ax.set_ylabel("y (m)")
            fig.colorbar(im, ax=ax, label="ERS", fraction=0.046)
        ax = axes[2]
        xx, yy = np.meshgrid(x, y)
        both = (act > 0) & (est > 0)
        t2 = (act > 0) & (est == 0)
        t3 = (act == 0) & (est > 0)
        ax.scatter(xx[both], yy[both], s=8, c="black", label="both > 0")
        ax.scatter(
            xx[t2],
            yy[t2],
            s=40,
            marker="^",
            facecolors="none",
            edgecolors="tab:blue",
            label="Type 2 (act > 0, est = 0)",
        )
        ax.scatter(
            xx[t3],
            yy[t3],
            s=40,
            marker="s",
            facecolors="none",
            edgecolors="tab:red",
            label="Type 3 (act = 0, est > 0)",
        )
        draw_scene(ax, label.scene)
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
        ax.set_aspect("equal")
        ax.set_title("error types")
        ax.legend(loc="upper right", fontsize=7)
        fig.suptitle(title or f"{len(label.scene.obstacles)} obstacles")
        buf = io.BytesIO()
        fig.savefig(buf, format="png", bbox_inches="tight")
        return buf.getvalue()
    finally:
        plt.close(fig)
