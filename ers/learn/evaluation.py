"""Accuracy of the estimator on held-out exactly labelled scenes (DESIGN section 5).

P = cells where ERS_est > 0 or ERS_act > 0; ARE = mean |est - act| over P per scene,
averaged per obstacle count (the paper's Table I). Type 2: act > 0 and est = 0. Type 3:
act = 0 and est > 0 (the dangerous one), both as fractions of P summed over scenes. Pose
success: ERS_act > 0 at the recommended pose (or, when nothing is recommended, nothing is
reachable); regret: max ERS_act - ERS_act there.
The baseline is the obstacle-free map masked by the table and base feasibility (what
inverse-reachability tools give), evaluated the same way in the same run.
"""

from __future__ import annotations

import json
import statistics
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ers.estimate.estimator import ErsEstimator, FreeMap
from ers.estimate.placement import recommend
from ers.exact import LabelResult
from ers.scene import Scene, Target
from ers.scene.masks import zero_cells

FloatArray = npt.NDArray[np.float64]

#: The paper's Table I: ARE per obstacle count (700 test scenes).
PAPER_ARE = {
    1: 0.0276,
    2: 0.0343,
    3: 0.0395,
    4: 0.0435,
    5: 0.0471,
    6: 0.0507,
    7: 0.0544,
    8: 0.0571,
    9: 0.0602,
}
PAPER_MEAN_ARE = 0.0458


#: Bands of the mount height base_z (m) for the family's second table: (label, lo, hi],
#: the first band closed below. The family draws -0.35, -0.20, -0.05 and +0.10, the
#: paper 0 (ers.scene.generator).
MOUNT_BANDS: tuple[tuple[str, float, float], ...] = (
    ("-0.40 to -0.25", -0.40, -0.25),
    ("-0.25 to -0.10", -0.25, -0.10),
    ("-0.10 to +0.05", -0.10, 0.05),
    ("+0.05 to +0.20", 0.05, 0.20),
)
#: Bands of the object's radius (m): the family draws 0.025, 0.04 and 0.06.
OBJECT_BANDS: tuple[tuple[str, float, float], ...] = (
    ("radius 0.02 to 0.03", 0.02, 0.03),
    ("radius 0.03 to 0.05", 0.03, 0.05),
    ("radius 0.05 to 0.085", 0.05, 0.085),
)


def band_of(value: float, bands: Sequence[tuple[str, float, float]]) -> str:
    """The label of the band holding ``value``, or "other"."""
    for i, (name, lo, hi) in enumerate(bands):
        if (lo <= value if i == 0 else lo < value) and value <= hi:
            return name
    return "other"


@dataclass
class SceneScore:
    obstacles: int
    are: float
    p_cells: int
    type2: int
    type3: int
    pose_ok: bool
    regret: float
    base_z: float = 0.0
    target_radius: float = 0.04
    target_height: float = 0.12
    #: the paper's fixed setting: the endless plane, no chair, the default object, base_z 0
    paper: bool = True


def score_scene(est: FloatArray, std: FloatArray, label: LabelResult) -> SceneScore:
    act = np.asarray(label.ers, dtype=np.float64)
    p = (est > 0) | (act > 0)
    are = float(np.abs(est - act)[p].mean()) if p.any() else 0.0
    cands = recommend(label.x, label.y, est, std, top_k=1)
    got = float(act[cands[0].row, cands[0].col]) if cands else 0.0
    # recommending nothing is right when nothing is reachable
    pose_ok = got > 0 if cands else float(act.max()) == 0.0
    return SceneScore(
        obstacles=len(label.scene.obstacles),
        are=are,
        p_cells=int(p.sum()),
        type2=int(((act > 0) & (est == 0)).sum()),
        type3=int(((act == 0) & (est > 0)).sum()),
        pose_ok=pose_ok,
        regret=float(act.max() - got),
        base_z=float(label.scene.base_z),
        target_radius=float(label.scene.target.radius),
        target_height=float(label.scene.target.height),
        paper=is_paper_setting(label.scene),
    )


def is_paper_setting(scene: Scene) -> bool:
    """Whether a scene is in the paper's fixed setting (DESIGN section 2)."""
    return (
        scene.endless_support()
        and scene.wheelchair is None
        and scene.target == Target()
        and scene.base_z == 0.0
    )


def baseline_estimate(free: FreeMap, label: LabelResult) -> tuple[FloatArray, FloatArray]:
    """Obstacle-free ERS at the label's cells, masked; zero spread."""
    pts = label.scene.grid.points().reshape(-1, 2)
    val = np.where(zero_cells(label.scene, pts), 0.0, free.at(pts))
    shape = (label.scene.grid.ny, label.scene.grid.nx)
    return val.reshape(shape), np.zeros(shape)


def summarise(scores: Sequence[SceneScore]) -> dict[str, Any]:
    by: dict[int, list[float]] = {}
    for s in scores:
        by.setdefault(s.obstacles, []).append(s.are)
    p_total = sum(s.p_cells for s in scores)
    mount: dict[str, list[float]] = {}
    size: dict[str, list[float]] = {}
    for s in scores:
        mount.setdefault(band_of(s.base_z, MOUNT_BANDS), []).append(s.are)
        size.setdefault(band_of(s.target_radius, OBJECT_BANDS), []).append(s.are)
    order_m = [b[0] for b in MOUNT_BANDS] + ["other"]
    order_s = [b[0] for b in OBJECT_BANDS] + ["other"]
    return {
        "are_by_mount_band": {k: float(statistics.fmean(mount[k])) for k in order_m if k in mount},
        "scenes_by_mount_band": {k: len(mount[k]) for k in order_m if k in mount},
        "are_by_object_band": {k: float(statistics.fmean(size[k])) for k in order_s if k in size},
        "scenes_by_object_band": {k: len(size[k]) for k in order_s if k in size},
        "paper_slice_scenes": sum(s.paper for s in scores),
        "scenes": len(scores),
        "mean_are": float(statistics.fmean(s.are for s in scores)) if scores else 0.0,
        "are_by_obstacles": {str(n): float(statistics.fmean(v)) for n, v in sorted(by.items())},
        "scenes_by_obstacles": {str(n): len(v) for n, v in sorted(by.items())},
        "type2_rate": sum(s.type2 for s in scores) / p_total if p_total else 0.0,
        "type3_rate": sum(s.type3 for s in scores) / p_total if p_total else 0.0,
        "pose_success": sum(s.pose_ok for s in scores) / len(scores) if scores else 0.0,
        "mean_regret": float(statistics.fmean(s.regret for s in scores)) if scores else 0.0,
    }


def evaluate(
    estimator: ErsEstimator,
    labels: Sequence[LabelResult],
    *,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Metrics of the estimator and of the obstacle-free baseline on ``labels``."""
    free = estimator.free_map_
    ours: list[SceneScore] = []
    base: list[SceneScore] = []
    for i, label in enumerate(labels):
        e = estimator.estimate(label.scene)
        ours.append(score_scene(e.ers, e.std, label))
        if free is not None:
            b, bs = baseline_estimate(free, label)
            base.append(score_scene(b, bs, label))
        if progress:
            progress(i + 1, len(labels))
    result = summarise(ours)
    result["baseline"] = summarise(base) if base else None
    paper = [s for s in ours if s.paper]
    if paper and len(paper) < len(ours):  # a family: the paper's setting as a slice
        result["paper_slice"] = summarise(paper)
    result["per_scene"] = [s.__dict__ for s in ours]
    return result


def not_worse(new: dict[str, Any], old: dict[str, Any] | None, tolerance: float = 1e-9) -> bool:
    """Retraining gate: the new model's mean ARE and Type 3 rate are not worse."""
    if not old:
        return True
    return bool(
        new["mean_are"] <= old["mean_are"] + tolerance
        and new["type3_rate"] <= old["type3_rate"] + tolerance
    )


def markdown_table(metrics: dict[str, Any]) -> str:
    """The paper's Table I on our data, with the baseline, and the other rates."""
    base = metrics.get("baseline") or {}
    lines = [
        "| obstacles | scenes | ARE (ours) | ARE (paper) | ARE (obstacle-free baseline) |",
        "|---:|---:|---:|---:|---:|",
    ]
    for n_str, are in metrics["are_by_obstacles"].items():
        n = int(n_str)
        b = base.get("are_by_obstacles", {}).get(n_str)
        lines.append(
            f"| {n} | {metrics['scenes_by_obstacles'][n_str]} | {are:.4f} | "
            f"{PAPER_ARE.get(n, float('nan')):.4f} | {'' if b is None else f'{b:.4f}'} |"
        )
    b_mean = base.get("mean_are")
    lines.append(
        f"| mean | {metrics['scenes']} | **{metrics['mean_are']:.4f}** | {PAPER_MEAN_ARE:.4f} | "
        f"{'' if b_mean is None else f'{b_mean:.4f}'} |"
    )
    lines += [
        "",
        "| metric | ours | baseline |",
        "|---|---:|---:|",
    ]
    for key, name in [
        ("type2_rate", "Type 2 cells (act > 0, est = 0) / P"),
        ("type3_rate", "Type 3 cells (act = 0, est > 0) / P"),
        ("pose_success", "recommended pose has ERS_act > 0"),
        ("mean_regret", "mean regret (max ERS_act - ERS_act at the pose)"),
    ]:
        b = base.get(key)
        lines.append(f"| {name} | {metrics[key]:.4f} | {'' if b is None else f'{b:.4f}'} |")
    if (
        len(metrics.get("are_by_mount_band", {})) > 1
        or len(metrics.get("are_by_object_band", {})) > 1
    ):
        lines += ["", "| mount height base_z (m) | scenes | ARE |", "|---|---:|---:|"]
        for k, v in metrics["are_by_mount_band"].items():
            lines.append(f"| {k} | {metrics['scenes_by_mount_band'][k]} | {v:.4f} |")
        lines += ["", "| object (m) | scenes | ARE |", "|---|---:|---:|"]
        for k, v in metrics["are_by_object_band"].items():
            lines.append(f"| {k} | {metrics['scenes_by_object_band'][k]} | {v:.4f} |")
    sl = metrics.get("paper_slice")
    if sl:
        lines += [
            "",
            f"The paper's fixed setting ({sl['scenes']} scenes): ARE {sl['mean_are']:.4f}, "
            f"Type 3 / P {sl['type3_rate']:.4f}, pose success {sl['pose_success']:.4f}.",
        ]
    return "\n".join(lines) + "\n"


def write_report(
    metrics: dict[str, Any],
    out_dir: Path,
    *,
    estimator: ErsEstimator | None = None,
    labels: Sequence[LabelResult] = (),
    header: str = "",
    n_pictures: int = 3,
    ablation_rows: Sequence[dict[str, Any]] = (),
    curve_rows: Sequence[dict[str, Any]] = (),
) -> list[Path]:
    """report.md, metrics.json and pictures (exact vs estimate; error types)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    md = out_dir / "report.md"
    text = f"# ERS estimator evaluation\n\n{header}\n\n{markdown_table(metrics)}"
    if ablation_rows:
        text += (
            "\n## Feature ablation\n\nEach row: 200 trees, same seed, trained on the same "
            "training set and evaluated on the same scenes as above.\n\n"
            + ablation_table(ablation_rows)
        )
    if curve_rows:
        text += (
            "\n## Learning curve\n\nEach row: the default model (200 trees, same seed) "
            "trained on the first n training scenes, evaluated on the scenes above "
            "(`learning-curve.png`).\n\n" + learning_curve_table(curve_rows)
        )
        curve = out_dir / "learning-curve.png"
        curve.write_bytes(learning_curve_png(curve_rows))
        written.append(curve)
    md.write_text(text)
    written.append(md)
    js = out_dir / "metrics.json"
    js.write_text(json.dumps(metrics, indent=1, allow_nan=False))
    written.append(js)
    if estimator is not None and labels:
        from ers.plot import render_comparison

        picks = _pick_scenes(labels, n_pictures)
        for label in picks:
            e = estimator.estimate(label.scene)
            n = len(label.scene.obstacles)
            path = out_dir / f"compare-{n}-obstacles-seed-{_seed_of(label)}.png"
            path.write_bytes(render_comparison(label, e.ers))
            written.append(path)
    return written


def _seed_of(label: LabelResult) -> str:
    return str(label.provenance.get("scene_seed", label.scene.digest()[:8]))


def _pick_scenes(labels: Sequence[LabelResult], n: int) -> list[LabelResult]:
    by_count = sorted(labels, key=lambda lab: len(lab.scene.obstacles))
    if len(by_count) <= n:
        return list(by_count)
    idx = np.linspace(0, len(by_count) - 1, n).round().astype(int)
    return [by_count[i] for i in idx]


#: Feature sets compared by the ablation: the paper's, then each extra feature added.
ABLATION_SETS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("paper (L1, L2, theta, L3, FF)", ("L1", "L2", "theta", "L3", "FF")),
    ("+ free_ers", ("L1", "L2", "theta", "L3", "FF", "free_ers")),
    ("+ free_ers, open_ers", ("L1", "L2", "theta", "L3", "FF", "free_ers", "open_ers")),
    ("+ free_ers, goal_ers", ("L1", "L2", "theta", "L3", "FF", "free_ers", "goal_ers")),
    (
        "all (the shipped model)",
        ("L1", "L2", "theta", "L3", "FF", "free_ers", "open_ers", "goal_ers"),
    ),
)


def ablation(
    train_labels: Sequence[LabelResult],
    eval_labels: Sequence[LabelResult],
    free: FreeMap,
    *,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """Train one 200-tree model per feature set on the same data and evaluate each."""
    rows = []
    for name, feats in ABLATION_SETS:
        if progress:
            progress(name)
        est = ErsEstimator(feature_names=feats, random_state=seed).fit(train_labels, free)
        rows.append({"features": name, **_summary_row(est, eval_labels)})
    return rows


def _summary_row(est: ErsEstimator, eval_labels: Sequence[LabelResult]) -> dict[str, Any]:
    """The figures of one trained model that the ablation and learning-curve rows show."""
    m = evaluate(est, eval_labels)
    return {
        "mean_are": m["mean_are"],
        "worst_obstacle_count_are": max(m["are_by_obstacles"].values()),
        "type3_rate": m["type3_rate"],
        "pose_success": m["pose_success"],
    }


def _summary_table(title: str, key: str, align: str, rows: Sequence[dict[str, Any]]) -> str:
    """Markdown table of :func:`_summary_row` rows, first column ``rows[i][key]``."""
    lines = [
        f"| {title} | mean ARE | worst obstacle-count ARE | Type 3 / P | pose success |",
        f"|{align}|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r[key]} | {r['mean_are']:.4f} | {r['worst_obstacle_count_are']:.4f} | "
            f"{r['type3_rate']:.4f} | {r['pose_success']:.3f} |"
        )
    return "\n".join(lines) + "\n"


def ablation_table(rows: Sequence[dict[str, Any]]) -> str:
    return _summary_table("features", "features", "---", rows)


def learning_curve(
    train_labels: Sequence[LabelResult],
    eval_labels: Sequence[LabelResult],
    free: FreeMap,
    sizes: Sequence[int],
    *,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """ARE on ``eval_labels`` of a default model trained on the first n training scenes,
    for each n of ``sizes`` (capped at the training set; scenes keep the dataset's order,
    which spreads obstacle counts evenly)."""
    rows = []
    for n in sorted({min(int(v), len(train_labels)) for v in sizes if int(v) > 0}):
        if progress:
            progress(f"{n} training scenes")
        est = ErsEstimator(random_state=seed).fit(train_labels[:n], free)
        rows.append({"train_scenes": n, **_summary_row(est, eval_labels)})
    return rows


def learning_curve_table(rows: Sequence[dict[str, Any]]) -> str:
    return _summary_table("training scenes", "train_scenes", "---:", rows)


def learning_curve_png(rows: Sequence[dict[str, Any]], paper_mean_are: float = 0.0458) -> bytes:
    """The learning curve as a PNG: mean and worst ARE against training scenes."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.0, 3.4), dpi=110)
    ax = fig.add_subplot(1, 1, 1)
    n = [r["train_scenes"] for r in rows]
    ax.plot(n, [r["mean_are"] for r in rows], "o-", label="mean ARE")
    ax.plot(n, [r["worst_obstacle_count_are"] for r in rows], "s--", label="worst obstacle count")
    ax.axhline(paper_mean_are, color="grey", lw=0.8, ls=":", label="paper, mean ARE")
    ax.set_xlabel("training scenes")
    ax.set_ylabel("ARE (ERS units)")
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()
