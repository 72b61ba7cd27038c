"""Does a model see the mount height? (run by hand; prints figures, asserts nothing)

    .venv/bin/python -m bench.quality.sees_difference --store NEW/models [--old OLD/models]
        [--scene examples/scene.json] [--base-z 0.0,-0.15] [--processes 2]

Labels the scene exactly at each ``--base-z`` (the labeller, default configuration;
minutes per new mount height: its goals and empty-scene bound), then estimates it with the
active model of each store and prints, per mount height and model: the ARE against the
exact label of that height (DESIGN section 5), the best pose and its estimated and exact
ERS, and how far the two heights' estimates differ (mean |difference| over the cells with
ERS > 0 in either). Issue 26's "it sees the difference": on the example scene the estimate
at base_z -0.15 m differs from the one at 0, and each is closer to its own exact label
than today's model is.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--store", required=True, help="the new model's store (ers train --store)")
    ap.add_argument("--old", default=None, help="today's model's store, to compare with")
    ap.add_argument("--scene", default="examples/scene.json")
    ap.add_argument("--base-z", default="0.0,-0.15", help="mount heights (m), comma-separated")
    ap.add_argument("--processes", type=int, default=2)
    args = ap.parse_args()

    import numpy as np

    from ers.estimate.estimator import ErsEstimator
    from ers.exact import ExactLabeller
    from ers.learn.evaluation import score_scene
    from ers.scene import load_scene
    from model_store import ModelStore

    base = json.loads(load_scene(Path(args.scene)).model_dump_json())
    heights = [float(v) for v in args.base_z.split(",")]
    models: dict[str, ErsEstimator] = {}
    for name, store in (("new", args.store), ("old", args.old)):
        if store:
            data, _ = ModelStore(Path(store)).load_artifact()
            models[name] = ErsEstimator.from_verified_bytes(data)
    from ers.scene import Scene

    scenes = [Scene.model_validate({**base, "base_z": z}) for z in heights]
    labels = []
    with ExactLabeller(processes=args.processes) as lab:
        for z, scene in zip(heights, scenes, strict=True):
            res = lab.label(scene)
            labels.append(res)
            print(
                f"exact label at base_z {z:+.2f} m: {res.provenance['seconds']:.1f} s", flush=True
            )
    rows: list[dict[str, Any]] = []
    maps: dict[str, list[Any]] = {name: [] for name in models}
    for z, scene, label in zip(heights, scenes, labels, strict=True):
        act = np.asarray(label.ers)
        for name, est in models.items():
            e = est.estimate(scene)
            maps[name].append(e.ers)
            sc = score_scene(e.ers, e.std, label)
            iy, ix = np.unravel_index(int(np.argmax(e.ers)), e.ers.shape)
            rows.append(
                {
                    "base_z": z,
                    "model": name,
                    "are": sc.are,
                    "best": (label.x[ix], label.y[iy]),
                    "best_est": float(e.ers[iy, ix]),
                    "best_act": float(act[iy, ix]),
                    "type3": sc.type3,
                    "p": sc.p_cells,
                }
            )
    print(
        "| base_z (m) | model | ARE vs its own exact label | best (x, y) m | est | exact "
        "| Type 3 / P |"
    )
    print("|---:|---|---:|---|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['base_z']:+.2f} | {r['model']} | {r['are']:.4f} | "
            f"({r['best'][0]:+.2f}, {r['best'][1]:+.2f}) | {r['best_est']:.3f} | "
            f"{r['best_act']:.3f} | {r['type3']} / {r['p']} |"
        )
    for name, ms in maps.items():
        for i in range(1, len(ms)):
            either = (ms[0] > 0) | (ms[i] > 0)
            diff = float(np.abs(ms[0] - ms[i])[either].mean()) if either.any() else 0.0
            print(
                f"{name}: mean |estimate at {heights[0]:+.2f} - estimate at {heights[i]:+.2f}| "
                f"= {diff:.4f} over {int(either.sum())} cells"
            )
    acts = [np.asarray(lab_.ers) for lab_ in labels]
    for i in range(1, len(acts)):
        either = (acts[0] > 0) | (acts[i] > 0)
        diff = float(np.abs(acts[0] - acts[i])[either].mean()) if either.any() else 0.0
        print(f"exact: mean |label at {heights[0]:+.2f} - label at {heights[i]:+.2f}| = {diff:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
