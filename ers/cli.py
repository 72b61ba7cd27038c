"""Command line: ``ers scene random``, ``ers label``, ``ers plot``, ``ers demo``.

Every command validates its input and exits with status 2 and a one-paragraph message on
bad input; no stack trace is printed for an error the user can fix.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ers.errors import ErsError

EXAMPLE_SCENE: dict[str, Any] = {
    "target": {"radius": 0.04, "height": 0.12},
    "obstacles": [
        {"center": [0.3, 0.2, 0.1], "size": [0.2, 0.2, 0.2], "yaw": 0.5},
        {"center": [-0.25, 0.3, 0.15], "size": [0.15, 0.3, 0.3], "yaw": -0.3},
        {"center": [0.05, 0.5, 0.1], "size": [0.3, 0.12, 0.2], "yaw": 0.1},
    ],
    "table": {"center": [0.0, 0.45], "size": [2.0, 1.0]},
    "base_z": 0.0,
}


def _write_json(path: Path, data: Any) -> None:
    from ers.fileio import atomic_write_json

    atomic_write_json(path, data)


def _positive_int(lo: int, hi: int) -> Any:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"must be between {lo} and {hi}, got {value}")
        return value

    return parse


class _Progress:
    """tqdm bars per stage, on stderr; silent with --quiet."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.bars: dict[str, Any] = {}

    def __call__(self, stage: str, done: int, total: int) -> None:
        if not self.enabled:
            return
        from tqdm import tqdm

        bar = self.bars.get(stage)
        if bar is None:
            bar = self.bars[stage] = tqdm(total=total, desc=f"labelling {stage}", unit="cell")
        bar.n = done
        bar.refresh()
        if done >= total:
            bar.close()

    def close(self) -> None:
        for bar in self.bars.values():
            bar.close()


def _planner_config(args: argparse.Namespace) -> Any:
    from ers.exact import PlannerConfig

    kwargs: dict[str, Any] = {}
    if args.max_iterations is not None:
        kwargs["max_iterations"] = args.max_iterations
    if args.seed is not None:
        kwargs["seed"] = args.seed
    return PlannerConfig(**kwargs)


def _scene_with_grid(scene: Any, args: argparse.Namespace) -> Any:
    if args.nx is None and args.ny is None:
        return scene
    from ers.scene import Grid

    g = scene.grid.model_dump()
    if args.nx is not None:
        g["nx"] = args.nx
    if args.ny is not None:
        g["ny"] = args.ny
    return scene.with_grid(Grid.model_validate(g))


def cmd_scene_random(args: argparse.Namespace) -> int:
    from ers.generate import random_scene

    scene = random_scene(args.obstacles, args.seed)
    _write_json(Path(args.out), scene.to_json_dict())
    print(f"wrote {args.out}: {len(scene.obstacles)} obstacles, seed {args.seed}")
    return 0


def run_label(scene: Any, args: argparse.Namespace) -> Any:
    from ers.exact import ExactLabeller

    progress = _Progress(not args.quiet)
    try:
        with ExactLabeller(
            _planner_config(args), processes=args.processes, progress=progress
        ) as lab:
            return lab.label(scene)
    finally:
        progress.close()


def cmd_label(args: argparse.Namespace) -> int:
    from ers.scene import load_scene

    scene = _scene_with_grid(load_scene(Path(args.scene)), args)
    result = run_label(scene, args)
    _write_json(Path(args.out), result.to_json())
    best = result.best_cell()
    where = (
        "no reachable cell"
        if best is None
        else (
            f"best cell x={result.x[best[1]]:.3f} m, y={result.y[best[0]]:.3f} m, "
            f"ERS {result.ers[best[0]][best[1]]:.3f}"
        )
    )
    print(
        f"wrote {args.out}: {scene.grid.nx}x{scene.grid.ny} cells in "
        f"{result.provenance['seconds']:.1f} s, normaliser {result.normaliser}, {where}"
    )
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from ers.plot import load_label, plot_label

    label = load_label(Path(args.label))
    plot_label(label, Path(args.out), title=args.title)
    print(f"wrote {args.out}")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """The README's main job: label the example scene and draw its heatmap."""
    from ers.plot import plot_label
    from ers.scene import parse_scene

    out = Path(args.out_dir)
    scene = _scene_with_grid(parse_scene(EXAMPLE_SCENE), args)
    _write_json(out / "scene.json", scene.to_json_dict())
    result = run_label(scene, args)
    _write_json(out / "label.json", result.to_json())
    plot_label(result.to_json(), out / "heatmap.png", title="Example scene: exact ERS")
    best = result.best_cell()
    print(f"labelled the example scene in {result.provenance['seconds']:.1f} s")
    if best is not None:
        print(
            f"best base position: x={result.x[best[1]]:.3f} m, y={result.y[best[0]]:.3f} m, "
            f"ERS {result.ers[best[0]][best[1]]:.3f}"
        )
    print(f"wrote {out / 'scene.json'}, {out / 'label.json'}, {out / 'heatmap.png'}")
    return 0


def cmd_dataset_generate(args: argparse.Namespace) -> int:
    from ers.dataset import generate

    bar: Any = None
    if not args.quiet:
        from tqdm import tqdm

        bar = tqdm(total=args.scenes, desc="dataset", unit="scene")

    def on_scene(done: int, total: int, seconds: float) -> None:
        if bar is not None:
            bar.n = done
            bar.refresh()

    try:
        report = generate(
            args.scenes,
            args.seed,
            Path(args.out),
            processes=args.processes,
            config=_planner_config(argparse.Namespace(max_iterations=None, seed=None)),
            on_scene=on_scene,
        )
    finally:
        if bar is not None:
            bar.close()
    print(
        f"{args.out}: {report.written} scenes labelled, {report.skipped} already there, "
        f"{report.seconds:.0f} s"
    )
    return 0


def _add_label_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--nx", type=_positive_int(1, 200), help="grid cells along x (default 20)")
    p.add_argument("--ny", type=_positive_int(1, 200), help="grid cells along y (default 20)")
    p.add_argument(
        "--processes",
        type=_positive_int(1, 256),
        default=None,
        help="local worker processes (default: all cores)",
    )
    p.add_argument(
        "--max-iterations",
        type=_positive_int(1, 1_000_000),
        default=None,
        help="RRT-Connect iterations per planning problem (default 300)",
    )
    p.add_argument("--seed", type=_positive_int(0, 2**31 - 1), default=None, help="planner seed")
    p.add_argument("--quiet", action="store_true", help="no progress bars")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ers", description="Ease of Reach Score for a wheelchair-mounted JACO2 arm."
    )
    sub = parser.add_subparsers(dest="command", required=True)

    scene = sub.add_parser("scene", help="make scenes")
    scene_sub = scene.add_subparsers(dest="scene_command", required=True)
    rnd = scene_sub.add_parser("random", help="a random scene from the paper's distribution")
    rnd.add_argument("--obstacles", type=_positive_int(0, 64), required=True)
    rnd.add_argument("--seed", type=_positive_int(0, 2**63 - 1), required=True)
    rnd.add_argument("--out", required=True, help="scene JSON file to write")
    rnd.set_defaults(func=cmd_scene_random)

    label = sub.add_parser("label", help="exact ERS label of a scene (slow)")
    label.add_argument("scene", help="scene JSON file")
    label.add_argument("--out", required=True, help="label JSON file to write")
    _add_label_options(label)
    label.set_defaults(func=cmd_label)

    plot = sub.add_parser("plot", help="heatmap picture of a label JSON file")
    plot.add_argument("label", help="label JSON file (from ers label)")
    plot.add_argument("--out", required=True, help="PNG file to write")
    plot.add_argument("--title", default=None)
    plot.set_defaults(func=cmd_plot)

    dataset = sub.add_parser("dataset", help="datasets of exactly labelled random scenes")
    dataset_sub = dataset.add_subparsers(dest="dataset_command", required=True)
    gen = dataset_sub.add_parser(
        "generate", help="label random scenes into a folder (resumable, parallel)"
    )
    gen.add_argument("--scenes", type=_positive_int(1, 999_999), required=True)
    gen.add_argument("--seed", type=_positive_int(0, 2146), required=True, help="base seed")
    gen.add_argument("--out", required=True, help="dataset folder")
    gen.add_argument("--processes", type=_positive_int(1, 256), default=None)
    gen.add_argument("--quiet", action="store_true", help="no progress bar")
    gen.set_defaults(func=cmd_dataset_generate)

    demo = sub.add_parser("demo", help="label the example scene and draw its heatmap")
    demo.add_argument("--out-dir", default="out", help="folder for scene, label and picture")
    _add_label_options(demo)
    demo.set_defaults(func=cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except ErsError as exc:
        print(f"ers: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ers: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
