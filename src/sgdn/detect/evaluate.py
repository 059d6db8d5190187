"""Scoring a :class:`~sgdn.detect.detector.GraspDetector` on a dataset with the rectangle metric.

The detector sees each test image exactly as a user's image (label-free evaluation crop, never
augmented); its grasps, mapped back to original pixels, are scored by
:func:`sgdn.metric.evaluate_predictions` against ``dataset.ground_truth(image_id)``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sgdn.detect.detector import GraspDetector
from sgdn.geometry import TriangleGrasp
from sgdn.metric import MetricSettings, evaluate_predictions


def detect_dataset(
    detector: GraspDetector,
    dataset: Any,
    image_ids: Sequence[str] | None = None,
    top_k: int = 1,
    batch_size: int = 8,
) -> tuple[dict[str, list[TriangleGrasp]], dict[str, float]]:
    """Grasps (original pixels, best first) of every image, and timing.

    Timing: ``images_per_s`` end to end (pre-processing, network, post-processing; image
    decoding from disk excluded) and ``seconds``.
    """
    if batch_size < 1:
        raise ValueError(f"batch size must be >= 1, got {batch_size}")
    ids = list(dataset.image_ids if image_ids is None else image_ids)
    position = {image_id: i for i, image_id in enumerate(dataset.image_ids)}
    unknown = [i for i in ids if i not in position]
    if unknown:
        raise ValueError(f"{len(unknown)} image ids are not in the dataset, e.g. {unknown[:3]}")
    predictions: dict[str, list[TriangleGrasp]] = {}
    seconds = 0.0
    uses_depth = detector.crop == "object" or detector.opening != "network"
    for start in range(0, len(ids), batch_size):
        chunk = ids[start : start + batch_size]
        samples = [dataset[position[i]] for i in chunk]
        images = [s.image for s in samples]
        depths = [s.depth for s in samples] if uses_depth else None
        begin = time.perf_counter()
        scales = [s.pixel_scale for s in samples]  # a spec's @scale=S, else None
        results = detector.detect(images, depth=depths, top_k=top_k, pixel_scale=scales)
        seconds += time.perf_counter() - begin
        for image_id, result in zip(chunk, results, strict=True):
            predictions[image_id] = result.grasps
    timing = {"seconds": seconds, "images_per_s": len(ids) / seconds if seconds > 0 else 0.0}
    return predictions, timing


def evaluate_detector(
    detector: GraspDetector,
    dataset: Any,
    image_ids: Sequence[str] | None = None,
    settings: MetricSettings | None = None,
    batch_size: int = 8,
) -> tuple[dict, dict[str, list[TriangleGrasp]]]:
    """The metric result (keys of ``sgdn eval-predictions``' OUT, plus ``images_per_s``) and
    the predictions."""
    settings = settings or MetricSettings()
    predictions, timing = detect_dataset(
        detector, dataset, image_ids, top_k=settings.top_k, batch_size=batch_size
    )
    ids = list(predictions)
    truth = {image_id: dataset.ground_truth(image_id) for image_id in ids}
    result = evaluate_predictions(predictions, truth, settings)
    result["images_per_s"] = timing["images_per_s"]
    return result, predictions


def evaluate_prediction_file(
    path: str | Path, dataset: Any, settings: MetricSettings | None = None
) -> dict:
    """Score a PRED.json file (:mod:`sgdn.predictions`) against every image of ``dataset``;
    the result of :func:`sgdn.metric.evaluate_predictions` with the dropped-record counts.

    Ids that match no image of ``dataset`` are an error (a file of another dataset, or ids
    named by another rule, would otherwise score 0 % without a word)."""
    from sgdn.predictions import read_predictions

    predictions, dropped = read_predictions(path)
    unknown = sorted(set(predictions) - set(dataset.image_ids))
    if unknown:
        raise ValueError(
            f"{path}: {len(unknown)} of {len(predictions)} image ids match no image of the "
            f"dataset (e.g. {unknown[:3]}; its ids look like {list(dataset.image_ids[:3])}): "
            "name each image by the id its loader gives it (sgdn.data.spec.image_id_of_file)"
        )
    truth = {image_id: dataset.ground_truth(image_id) for image_id in dataset.image_ids}
    result = evaluate_predictions(predictions, truth, settings or MetricSettings())
    result["num_dropped_predictions"] = dropped
    result["num_dropped_ground_truth"] = dataset.num_dropped_rectangles
    return result


def write_failures(
    out_dir: str | Path,
    dataset: Any,
    result: dict,
    predictions: dict[str, list[TriangleGrasp]],
    limit: int | None = None,
) -> list[Path]:
    """``out_dir/<image_id>.png`` for every image scored wrong: ground truth in green (and
    region-label pixels tinted green), the prediction drawn over it, like the paper's failure
    figure."""
    from sgdn.detect.drawing import TRUTH_RGB, draw_grasps, save_png

    position = {image_id: i for i, image_id in enumerate(dataset.image_ids)}
    written = []
    wrong = [image_id for image_id, ok in result["per_image"].items() if not ok]
    for image_id in wrong[:limit]:
        sample = dataset[position[image_id]]
        image = sample.image.copy()
        truth = dataset.ground_truth(image_id)
        if truth.label is not None:
            mask = truth.label.confidence > 0
            image[mask] = (0.5 * image[mask] + 0.5 * np.array(TRUTH_RGB)).astype(np.uint8)
        drawn = draw_grasps(image, predictions.get(image_id, [])[:1], truth.rectangles)
        safe = image_id.replace("/", "_")
        written.append(save_png(Path(out_dir) / f"{safe}.png", drawn))
    return written


def format_table(rows: Sequence[dict]) -> str:
    """The paper's Table I/II layout: one row per split with accuracy, k and fps."""
    lines = [f"{'split':<14}{'k':>5}{'accuracy':>11}{'fps':>9}{'images':>8}"]
    for row in rows:
        k = row.get("num_angle_bins", "")
        lines.append(
            f"{row['split']:<14}{k!s:>5}{100 * row['accuracy']:>10.2f}%"
            f"{row['images_per_s']:>9.1f}{row['num_images']:>8}"
        )
    return "\n".join(lines)
