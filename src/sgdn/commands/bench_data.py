"""``sgdn bench-data``: training samples per second per data worker (:mod:`sgdn.data.benchmark`)."""

from __future__ import annotations

import argparse

NAME = "bench-data"
HELP = "Benchmark training-data samples/s per worker at 320x320 and the bytes per sample."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", dest="json_out", help="write the result as JSON here")
    parser.add_argument("--num", type=int, default=60, help="samples per kind (60)")
    parser.add_argument("--size", type=int, default=320, help="crop size (320)")
    parser.add_argument("--bins", type=int, default=120, help="angle classes k (reported)")
    parser.add_argument(
        "--repeat", type=int, default=3, help="passes per kind; the best is reported (3)"
    )


def run(args: argparse.Namespace) -> int:
    from sgdn.data.benchmark import benchmark_data
    from sgdn.io import atomic_write_json

    result = benchmark_data(args.num, args.size, args.bins, args.repeat)
    if args.json_out:
        atomic_write_json(args.json_out, result)
    return 0
