"""``sgdn eval``: a checkpoint's rectangle-metric accuracy on a held-out split, as a paper row.

The held-out images are the ones training held out: the split is recomputed from the
checkpoint's ``data`` settings (``split_seed``, ``test_fraction``) with the split named by
``--split`` (``all`` scores every image). Images go through the label-free evaluation crop of
the checkpoint (never augmented, never the label-centred crop unless ``--crop label``).
"""

from __future__ import annotations

import argparse
import sys

from sgdn.commands._options import (
    add_detect_arguments,
    add_metric_arguments,
    add_model_arguments,
    detector_from_args,
    metric_settings_from_args,
    model_source,
)

NAME = "eval"
HELP = "Evaluate a checkpoint on a dataset split with the rectangle metric (accuracy, k, fps)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_model_arguments(parser)
    parser.add_argument("--data", required=True, help="dataset spec FORMAT:PATH")
    parser.add_argument(
        "--split",
        choices=["image-wise", "object-wise", "all"],
        default="image-wise",
        help="held-out part to score (recomputed from the checkpoint's split settings)",
    )
    add_metric_arguments(parser)
    parser.add_argument("--json", dest="json_out", help="write the result as JSON to this file")
    parser.add_argument("--failures", help="folder for the images scored wrong, drawn")
    parser.add_argument("--predictions-out", help="write the predictions as PRED.json")
    parser.add_argument("--batch-size", type=int, default=8)
    parser.add_argument("--device", default="auto", help="cpu, cuda, cuda:1 or auto")
    add_detect_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from sgdn.data import open_dataset
    from sgdn.data.splits import held_out_ids
    from sgdn.detect.evaluate import evaluate_detector, format_table, write_failures
    from sgdn.io import atomic_write_json, check_writable, check_writable_folder
    from sgdn.metric import format_result, result_warnings
    from sgdn.predictions import write_predictions

    settings = metric_settings_from_args(args)
    for path in (args.json_out, args.predictions_out):
        if path:
            check_writable(path)  # before the work, not after it
    if args.failures:
        check_writable_folder(args.failures)
    detector = detector_from_args(args)
    dataset = open_dataset(args.data)
    ids = held_out_ids(dataset, detector.config.data, args.split)
    result, predictions = evaluate_detector(detector, dataset, ids, settings, args.batch_size)
    result.update(
        data=args.data,
        split=args.split,
        checkpoint=model_source(args),
        num_angle_bins=detector.num_angle_bins,
        crop=detector.crop,
        opening=detector.opening,
        sigma=detector.decoder.sigma,
        min_opening_px=detector.decoder.min_opening_px,
        point_score=detector.decoder.point_score,
        tta=detector.tta,
        num_dropped_predictions=0,
        num_dropped_ground_truth=dataset.num_dropped_rectangles,
        device=str(detector.device),
        dtype=detector.dtype,
        backend=detector.backend,
    )
    print(format_table([result]))
    print(format_result(result))
    for line in result_warnings(result, args.data):
        print(f"  warning: {line}", file=sys.stderr)
    if args.failures:
        written = write_failures(args.failures, dataset, result, predictions)
        print(f"wrote {len(written)} failure image(s) to {args.failures}")
    if args.predictions_out:
        write_predictions(args.predictions_out, predictions)
    if args.json_out:
        atomic_write_json(args.json_out, result)
    return 0
