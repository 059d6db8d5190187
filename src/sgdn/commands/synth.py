"""``sgdn synth``: write synthetic table scenes as an sgdn, Cornell or Jacquard folder."""

from __future__ import annotations

import argparse

NAME = "synth"
HELP = "Generate synthetic top-down grasp scenes (RGB, depth, masks, labels, rectangles)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--num", type=int, required=True, help="number of scenes")
    parser.add_argument("--seed", type=int, default=0, help="scene i uses scene_seed(seed, i)")
    parser.add_argument(
        "--format", choices=["sgdn", "cornell", "jacquard"], default="sgdn", help="folder layout"
    )
    parser.add_argument("--size", type=int, default=320, help="image side in pixels (320)")
    parser.add_argument("--min-objects", type=int, default=1)
    parser.add_argument("--max-objects", type=int, default=4)
    parser.add_argument(
        "--types",
        default=None,
        help="comma-separated object types (bar,box,disc,L,T,mug); default: all",
    )
    parser.add_argument("--wall-prob", type=float, default=None, help="chance of a wall")
    parser.add_argument("--near-prob", type=float, default=None, help="chance of tight placement")
    parser.add_argument(
        "--style", choices=["plain", "tabletop"], default="plain",
        help="tabletop: domain-randomised to look like real tabletop photos (labels unchanged)",
    )  # fmt: skip


def config_from_args(args: argparse.Namespace):
    from dataclasses import replace

    from sgdn.data.synth import SynthConfig

    cfg = SynthConfig(
        image_size=args.size, min_objects=args.min_objects, max_objects=args.max_objects,
        style=args.style,
    )  # fmt: skip
    if args.types:
        cfg = replace(
            cfg, object_types=tuple(t.strip() for t in args.types.split(",") if t.strip())
        )
    if args.wall_prob is not None:
        cfg = replace(cfg, wall_prob=args.wall_prob)
    if args.near_prob is not None:
        cfg = replace(cfg, near_prob=args.near_prob)
    return cfg


def run(args: argparse.Namespace) -> int:
    import time

    from sgdn.data.writers import write_synthetic_dataset

    start = time.perf_counter()
    out = write_synthetic_dataset(
        args.out, args.num, args.seed, args.format, config_from_args(args)
    )
    elapsed = time.perf_counter() - start
    print(f"wrote {args.num} {args.format} scenes to {out} in {elapsed:.1f} s")
    return 0
