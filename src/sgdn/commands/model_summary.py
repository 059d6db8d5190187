"""``sgdn model-summary``: parameter count and map shapes of a configured SGDN."""

from __future__ import annotations

import argparse

NAME = "model-summary"
HELP = "Print the parameter count, feature-map and output shapes of a config's network."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", required=True, help="experiment YAML (configs/*.yaml)")
    parser.add_argument("--json", metavar="OUT", help="also write the summary as JSON")
    parser.add_argument(
        "--input-size", type=int, default=320, help="side of the 1x3xNxN probe input (320)"
    )
    parser.add_argument(
        "overrides", nargs="*", metavar="section.field=value", help="config overrides"
    )


def run(args: argparse.Namespace) -> int:
    from sgdn.config import load_config
    from sgdn.io import atomic_write_json, check_writable
    from sgdn.model.summary import summarize

    if args.json:
        check_writable(args.json)  # before the network is built, not after it
    cfg = load_config(args.config, args.overrides)
    summary = summarize(cfg.model, args.input_size)
    print(f"SGDN {summary['backbone']}, k = {summary['num_angle_bins']}")
    print(f"parameters:    {summary['parameters']:,} ({summary['parameters'] / 1e6:.1f} M)")
    print(f"input:         {summary['input_shape']}")
    print(f"feature maps:  {summary['feature_shape']}")
    for name, shape in summary["output_shapes"].items():
        print(f"{name + ':':<14} {shape}")
    if args.json:
        atomic_write_json(args.json, summary)
    return 0
