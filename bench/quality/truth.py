"""The oracle on the exact labeller (run by hand; prints figures, asserts nothing).

    .venv/bin/python -m bench.quality.truth [SCENE.json ...] [--random 3,6,9 --per-count 2
        --seed-base 880101] [--sample N] [--bound-sample M] [--edge] [--family]
        [--processes 2] [--out report/truth]

Each scene is labelled by the exact labeller (default configuration), then the oracle of
:mod:`ers.exact.oracle` searches every (cell, direction) that the label calls unreachable
while the empty-scene bound calls it reachable (or a seeded sample of N of them): dense
rolls and other IK seeds with goals checked in the scene, RRT-Connect 5,000 iterations x 3
seeds, then BIT*, every found path re-checked at 0.005 rad. It also re-checks the counted
paths of 8 cells per scene with PyBullet's pairwise distance queries (false positives),
and with --bound-sample M tests M pairs that the empty-scene bound calls unreachable.
--edge makes the oracle's IK also aim inside the grasp tolerance's edge (where the audit
of issue 26 found reachable pairs the bound lacks); --family draws the random scenes from
the wheelchair family (the chair, a slab table, object sizes) instead of the paper's.
Prints a table (miss rate of the best-known reachable pairs, mean and max |dERS|, cells
that flip from 0 to > 0, false positives) and writes it to OUT.md and OUT.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Any


def _audit_one(args: tuple[str, dict[str, Any], int | None, int, bool]) -> dict[str, Any]:
    from ers.exact import ExactLabeller, LabelResult
    from ers.exact.oracle import OracleConfig, audit
    from ers.scene import Scene

    scene_json, label_doc, sample, bound_sample, edge = args
    scene = Scene.model_validate_json(scene_json)
    label = LabelResult.from_json(label_doc)
    config = (
        OracleConfig(edge_pulls=EDGE_PULLS, edge_samples=EDGE_SAMPLES) if edge else OracleConfig()
    )
    with ExactLabeller(processes=1) as lab:
        report = audit(scene, label, lab, config=config, sample=sample, bound_sample=bound_sample)
        return report.to_json()


#: With --edge: the oracle's IK also aims this far inside the tolerance's edge (fractions
#: of the position tolerance, the axis tilted too): ers.exact.oracle.OracleConfig.edge_pulls
EDGE_PULLS = (0.5, 0.85)
#: With --edge: and at this many poses spread through the tolerance, from the oracle's
#: nearest misses (ers.exact.oracle.OracleConfig.edge_samples; twice the labeller's 96,
#: from another sample stream)
EDGE_SAMPLES = 192


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("scenes", nargs="*", help="scene JSON files")
    ap.add_argument("--random", default="3,6,9", help="obstacle counts of random scenes")
    ap.add_argument("--per-count", type=int, default=2, help="random scenes per count")
    ap.add_argument("--seed-base", type=int, default=880101, help="first random scene seed")
    ap.add_argument("--sample", type=int, default=None, help="candidate pairs per scene")
    ap.add_argument("--bound-sample", type=int, default=0)
    ap.add_argument(
        "--edge",
        action="store_true",
        help="the oracle also looks near the grasp tolerance's edge (issue 26, part 0)",
    )
    ap.add_argument(
        "--family",
        action="store_true",
        help="random scenes of the wheelchair family (ers.scene.generator)",
    )
    ap.add_argument("--processes", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--out", default="report/truth")
    args = ap.parse_args()

    from ers.exact import ExactLabeller
    from ers.scene import load_scene
    from ers.scene.generator import random_family_scene, random_scene

    named: list[tuple[str, Any]] = [(p, load_scene(Path(p))) for p in args.scenes]
    if not args.scenes and args.random:
        seed = args.seed_base
        for n in (int(v) for v in args.random.split(",")):
            for _ in range(args.per_count):
                scene = random_family_scene(n, seed) if args.family else random_scene(n, seed)
                named.append((f"random {n} obstacles seed {seed}", scene))
                seed += 1
    t0 = time.perf_counter()
    labels = []
    with ExactLabeller(processes=args.processes) as lab:
        for name, scene in named:
            res = lab.label(scene)
            labels.append(res)
            print(f"labelled {name}: {res.provenance['seconds']:.1f} s", flush=True)
    tasks = [
        (scene.model_dump_json(), lab_.to_json(), args.sample, args.bound_sample, args.edge)
        for (_, scene), lab_ in zip(named, labels, strict=True)
    ]
    with ProcessPoolExecutor(args.processes, mp_context=get_context("spawn")) as pool:
        reports = list(pool.map(_audit_one, tasks))
    rows = []
    head = (
        "| scene | labelled pairs | candidates | checked | oracle found | miss rate | "
        "mean abs dERS | max abs dERS | cells 0 -> >0 | paths re-checked | false positives |"
    )
    rows.append(head)
    rows.append("|" + "---|" * 11)
    tot_lab = tot_miss = 0.0
    tot_fp = tot_flips = 0
    d_means = []
    for (name, _), r in zip(named, reports, strict=True):
        tot_lab += r["labelled_pairs"]
        tot_miss += r["est_missed"]
        tot_fp += r["false_positives"]
        tot_flips += len(r["flips"])
        d_means.append(r["mean_abs_d_ers"])
        rows.append(
            f"| {name} | {r['labelled_pairs']} | {r['candidates']} | {r['checked']} | "
            f"{r['found']} | {100 * r['miss_rate']:.2f} % | {r['mean_abs_d_ers']:.4f} | "
            f"{r['max_abs_d_ers']:.4f} | {len(r['flips'])} | {r['fp_paths_checked']} | "
            f"{r['false_positives']} |"
        )
    rate = tot_miss / (tot_lab + tot_miss) if tot_lab + tot_miss else 0.0
    mean_d = sum(d_means) / len(d_means) if d_means else 0.0
    summary = (
        f"all scenes: miss rate {100 * rate:.2f} % of the best-known reachable pairs, "
        f"mean |dERS| {mean_d:.4f}, {tot_flips} cells 0 -> >0, {tot_fp} false positives"
    )
    if args.bound_sample:
        bc = sum(r["bound_checked"] for r in reports)
        bf = sum(r["bound_found"] for r in reports)
        bp = sum(r["bound_population"] for r in reports)
        summary += f"; bound: {bf} of {bc} sampled unreachable empty-scene pairs reached"
        if bc:
            # a pair is reachable in a scene only if it is in the scene's empty scene: each
            # scene's found share of its sample, scaled to its population, over-estimates
            # the scene's misses outside the bound (estimated; the rule of three's 95 %
            # bound, at least 3 found per sample, for the upper figure)
            outside = sum(
                r["bound_found"] / r["bound_checked"] * r["bound_population"]
                for r in reports
                if r["bound_checked"]
            )
            upper = sum(
                max(r["bound_found"], 3) / r["bound_checked"] * r["bound_population"]
                for r in reports
                if r["bound_checked"]
            )
            est = (tot_miss + outside) / (tot_lab + tot_miss + outside)
            hi = (tot_miss + upper) / (tot_lab + tot_miss + upper)
            summary += (
                f" (of {bp}); miss rate including pairs outside the bound: estimated "
                f"{100 * est:.2f} %, at most {100 * hi:.2f} % (95 %, rule of three)"
            )
    elapsed = time.perf_counter() - t0
    cmd = "-m bench.quality.truth " + " ".join(sys.argv[1:])
    text = "\n".join(
        [
            "# Truth test: the oracle on the exact labeller",
            "",
            f"Command: `.venv/bin/python {cmd.strip()}` ({elapsed:.0f} s on this machine).",
            "",
            *rows,
            "",
            summary,
            "",
        ]
    )
    print(text)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".md").write_text(text)
    out.with_suffix(".json").write_text(
        json.dumps({"command": cmd, "scenes": [n for n, _ in named], "reports": reports}, indent=1)
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
