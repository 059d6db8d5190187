"""``sgdn demo``: the whole job on embedded data, on a CPU, in under ten minutes (:mod:`sgdn.demo`)."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "demo"
HELP = (
    "Train and evaluate the small model on synthetic scenes (CPU, < 10 min); see DIR/metrics.json."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from sgdn.demo import DemoSettings

    defaults = DemoSettings()
    parser.add_argument("--out", default="demo_out", help="output folder (default demo_out)")
    parser.add_argument(
        "--minutes", type=float, default=defaults.minutes,
        help=f"training budget in minutes (default {defaults.minutes:g})",
    )  # fmt: skip
    parser.add_argument("--train-scenes", type=int, default=defaults.train_scenes)
    parser.add_argument("--test-scenes", type=int, default=defaults.test_scenes)
    parser.add_argument("--val-scenes", type=int, default=defaults.val_scenes)
    parser.add_argument("--seed", type=int, default=defaults.seed)
    parser.add_argument("--config", default=None, help="default: configs/cpu_small.yaml")
    parser.add_argument(
        "--overlays", type=int, default=defaults.overlays, help="test scenes to draw"
    )
    parser.add_argument(
        "--sim-trials", type=int, default=defaults.sim_trials,
        help=f"simulated grasp trials at the end (default {defaults.sim_trials}; 0: none)",
    )  # fmt: skip
    parser.add_argument(
        "overrides", nargs="*", default=[], help="config overrides, e.g. train.lr=2e-3"
    )


def run(args: argparse.Namespace) -> int:
    from sgdn.demo import DemoSettings, format_demo_table, run_demo
    from sgdn.metric import format_result

    settings = DemoSettings(
        out=Path(args.out),
        minutes=args.minutes,
        train_scenes=args.train_scenes,
        val_scenes=args.val_scenes,
        test_scenes=args.test_scenes,
        seed=args.seed,
        config=Path(args.config) if args.config else None,
        overlays=args.overlays,
        sim_trials=args.sim_trials,
        overrides=tuple(args.overrides),
    )
    result = run_demo(settings)
    print(format_demo_table(result))
    print(format_result(result))
    print(
        f"wrote {args.out}/checkpoint.pt, metrics.json, curves.png, overlays/. Next: "
        f"sgdn predict --checkpoint {args.out}/checkpoint.pt IMAGE --out preds"
    )
    return 0
