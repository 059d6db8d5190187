"""``sgdn eval-predictions``: score any model's grasps against a dataset's ground truth."""

from __future__ import annotations

import argparse
import json

NAME = "eval-predictions"
HELP = "Score a PRED.json of triangle grasps against a dataset with the rectangle metric."


def add_metric_arguments(parser: argparse.ArgumentParser) -> None:
    """The metric's flags, shared by every command that scores grasps."""
    parser.add_argument(
        "--angle-mode",
        choices=["symmetric", "directional"],
        default=None,
        help="compare angles mod pi (symmetric) or on the circle mod 2pi (directional); "
        "default: what the ground truth supports",
    )
    parser.add_argument(
        "--iou", choices=["exact", "raster"], default="exact", help="IoU on polygons or pixels"
    )
    parser.add_argument(
        "--jaw",
        choices=["base", "half-opening"],
        default="base",
        help="jaw size of the predicted rectangle: the triangle base d, or opening/2",
    )
    parser.add_argument(
        "--top-k", type=int, default=1, help="an image is correct if any of its top K grasps is"
    )
    parser.add_argument("--angle-threshold", type=float, default=30.0, help="degrees (default 30)")
    parser.add_argument("--iou-threshold", type=float, default=0.25, help="default 0.25")


def metric_settings_from_args(args: argparse.Namespace):
    from sgdn.metric import MetricSettings

    return MetricSettings(
        angle_threshold_deg=args.angle_threshold,
        iou_threshold=args.iou_threshold,
        angle_mode=args.angle_mode,
        iou=args.iou,
        jaw=args.jaw,
        top_k=args.top_k,
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--predictions", required=True, help="PRED.json (see sgdn.predictions)")
    parser.add_argument(
        "--data", required=True, help="dataset spec FORMAT:PATH, e.g. cornell:/data/cornell"
    )
    add_metric_arguments(parser)
    parser.add_argument("--json", dest="json_out", help="write the result as JSON to this file")


def format_result(result: dict) -> str:
    s = result["settings"]
    return (
        f"accuracy {100 * result['accuracy']:.2f}% ({result['num_correct']}/{result['num_images']} images)"
        f"  angle<{s['angle_threshold_deg']:g}deg {s['angle_mode']}, IoU>{s['iou_threshold']:g} {s['iou']},"
        f" jaw={s['jaw']}, top-{s['top_k']}"
    )


def run(args: argparse.Namespace) -> int:
    from sgdn.data import open_dataset
    from sgdn.io import atomic_write_json
    from sgdn.metric import evaluate_predictions
    from sgdn.predictions import read_predictions

    settings = metric_settings_from_args(args)
    predictions, dropped = read_predictions(args.predictions)
    dataset = open_dataset(args.data)
    truth = {image_id: dataset.ground_truth(image_id) for image_id in dataset.image_ids}
    result = evaluate_predictions(predictions, truth, settings)
    result["data"] = args.data
    result["num_dropped_predictions"] = dropped
    result["num_dropped_ground_truth"] = getattr(dataset, "num_dropped_rectangles", 0)
    print(format_result(result))
    if result["num_missing_predictions"]:
        print(
            f"  {result['num_missing_predictions']} images had no prediction (counted as failures)"
        )
    if result["num_unknown_predictions"]:
        print(
            f"  {result['num_unknown_predictions']} predicted image ids are not in {args.data} (ignored)"
        )
    if args.json_out:
        atomic_write_json(args.json_out, result)
    else:
        json.dumps(result)  # fail here, not later, if the result is not serialisable
    return 0
