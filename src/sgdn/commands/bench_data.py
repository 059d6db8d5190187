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
    parser.add_argument(
        "--data", default=None,
        help="a real dataset (FORMAT:PATH): measure its training pipeline, decoding every file "
        "and from the decode-and-resize cache",
    )  # fmt: skip
    parser.add_argument(
        "--config", default=None,
        help="experiment whose training pipeline --data is measured with (default: the "
        "packaged configs/tabletop_small.yaml)",
    )  # fmt: skip


def run(args: argparse.Namespace) -> int:
    from sgdn.data.benchmark import benchmark_data, benchmark_real_data
    from sgdn.io import atomic_write_json, check_writable

    if args.json_out:
        check_writable(args.json_out)  # before the work, not after it
    if args.data:
        from sgdn.config import load_config, packaged_config

        config = args.config or packaged_config("tabletop_small")
        result = benchmark_real_data(args.data, load_config(config), args.repeat)
    else:
        result = benchmark_data(args.num, args.size, args.bins, args.repeat)
    if args.json_out:
        atomic_write_json(args.json_out, result)
    return 0
