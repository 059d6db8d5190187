"""``sgdn eval-predictions``: score any model's grasps against a dataset's ground truth."""

from __future__ import annotations

import argparse
import sys

from sgdn.commands._options import add_metric_arguments, metric_settings_from_args

NAME = "eval-predictions"
HELP = "Score a PRED.json of triangle grasps against a dataset with the rectangle metric."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--predictions", required=True, help="PRED.json (see sgdn.predictions)")
    parser.add_argument(
        "--data", required=True, help="dataset spec FORMAT:PATH, e.g. cornell:/data/cornell"
    )
    add_metric_arguments(parser)
    parser.add_argument("--json", dest="json_out", help="write the result as JSON to this file")


def run(args: argparse.Namespace) -> int:
    from sgdn.data import open_dataset
    from sgdn.detect.evaluate import evaluate_prediction_file
    from sgdn.io import atomic_write_json, check_writable
    from sgdn.metric import format_result, result_warnings

    if args.json_out:
        check_writable(args.json_out)
    result = evaluate_prediction_file(
        args.predictions, open_dataset(args.data), metric_settings_from_args(args)
    )
    result["data"] = args.data
    print(format_result(result))
    for line in result_warnings(result, args.data):
        print(f"  warning: {line}", file=sys.stderr)
    if args.json_out:
        atomic_write_json(args.json_out, result)
    return 0
