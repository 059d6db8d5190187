"""The rectangle metric (what "accuracy on Cornell" means in the field).

A predicted triangle grasp is correct if, for at least one ground-truth rectangle,

1. the angle difference is below ``angle_threshold_deg`` (30 degrees), compared modulo ``pi``
   (``angle_mode="symmetric"``, parallel-jaw ground truth) or on the circle modulo ``2*pi``
   (``angle_mode="directional"``, one-directional three-finger labels); and
2. the IoU (Jaccard index) of the predicted and the ground-truth rectangle is above
   ``iou_threshold`` (0.25).

The predicted rectangle has the triangle's centre, direction ``theta`` and opening ``width``;
its jaw is the triangle base ``d`` (``jaw="base"``) or ``width / 2`` (``jaw="half-opening"``,
the field's public code). IoU is exact on polygons (``iou="exact"``, shapely) or counts pixels
of both rectangles rasterised with ``skimage.draw.polygon`` (``iou="raster"``, as the field's
public code does).

Against pixel-level region labels (no rectangles), the ground truth of a prediction is built
from the label pixels within ``label_radius`` pixels of the predicted centre: one rectangle per
pixel and label angle (centre = that pixel, angle = label direction, opening = label width,
jaw = the prediction's jaw); pixels with unconstrained angle match any direction. Angles are
always compared with wrap-around, never as raw class indices.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Literal

import numpy as np

from sgdn.data.sample import GraspLabel, GroundTruth
from sgdn.geometry import AngleMode, TriangleGrasp, angle_difference, rectangle_corners_array

IouMode = Literal["exact", "raster"]
JawMode = Literal["base", "half-opening"]


@dataclass(frozen=True)
class MetricSettings:
    """Settings of the rectangle metric; every report states them."""

    angle_threshold_deg: float = 30.0
    iou_threshold: float = 0.25
    angle_mode: AngleMode | None = None  # None: what the ground truth supports
    iou: IouMode = "exact"
    jaw: JawMode = "base"
    top_k: int = 1
    label_radius: float = 2.0  # pixels, for region labels only

    def __post_init__(self) -> None:
        if self.angle_mode not in (None, "symmetric", "directional"):
            raise ValueError(
                f"angle_mode must be symmetric or directional, got {self.angle_mode!r}"
            )
        if self.iou not in ("exact", "raster"):
            raise ValueError(f"iou must be 'exact' or 'raster', got {self.iou!r}")
        if self.jaw not in ("base", "half-opening"):
            raise ValueError(f"jaw must be 'base' or 'half-opening', got {self.jaw!r}")
        if self.top_k < 1:
            raise ValueError(f"top_k must be >= 1, got {self.top_k}")
        if not 0 < self.angle_threshold_deg <= 180:  # NaN fails too
            raise ValueError(
                f"angle threshold must be in (0, 180] degrees, got {self.angle_threshold_deg}"
            )
        if not 0 <= self.iou_threshold < 1:
            raise ValueError(f"IoU threshold must be in [0, 1), got {self.iou_threshold}")
        if not self.label_radius >= 0:
            raise ValueError(f"label radius must be >= 0 pixels, got {self.label_radius}")


def rectangle_iou(a: np.ndarray, b: np.ndarray, mode: IouMode = "exact") -> float:
    """IoU of two rectangles ``[x, y, angle, opening, jaw]`` (pixels, radians).

    ``exact``: polygon intersection over union (shapely). ``raster``: both rectangles are
    rasterised with ``skimage.draw.polygon`` (pixels whose centres lie inside) and the pixels of
    the intersection are divided by those of the union; an empty union gives 0.
    """
    corners = rectangle_corners_array(np.stack([np.asarray(a), np.asarray(b)]))
    if mode == "exact":
        from shapely.geometry import Polygon

        pa, pb = Polygon(corners[0]), Polygon(corners[1])
        union = pa.union(pb).area
        return float(pa.intersection(pb).area / union) if union > 0 else 0.0
    if mode == "raster":
        from skimage.draw import polygon

        offset = np.floor(corners.reshape(-1, 2).min(axis=0)) - 1.0
        shifted = corners - offset
        shape = tuple(int(v) + 2 for v in np.ceil(shifted.reshape(-1, 2).max(axis=0))[::-1])
        canvas = np.zeros(shape, np.uint8)
        for quad in shifted:
            rr, cc = polygon(quad[:, 1], quad[:, 0], shape=shape)
            canvas[rr, cc] += 1
        union = int(np.count_nonzero(canvas))
        return float(np.count_nonzero(canvas == 2) / union) if union else 0.0
    raise ValueError(f"iou mode must be 'exact' or 'raster', got {mode!r}")


def prediction_rectangle(grasp: TriangleGrasp, jaw: JawMode = "base") -> np.ndarray:
    """``[x, y, theta, width, jaw]`` of a predicted triangle (see the module docstring)."""
    jaw_px = grasp.base if jaw == "base" else grasp.width / 2.0
    return np.array([grasp.x, grasp.y, grasp.theta, grasp.width, jaw_px])


def rectangles_from_label(
    label: GraspLabel, point: tuple[float, float], radius: float, pred_angle: float, jaw_px: float
) -> np.ndarray:
    """Directional ground-truth rectangles from region-label pixels near ``point = (x, y)``.

    One rectangle per label pixel within ``radius`` px and per label angle at it (centre = the
    pixel, angle = the label direction, opening = the label width, jaw = ``jaw_px``). A pixel
    with unconstrained angle gives one rectangle along ``pred_angle``. Returns ``(N, 5)``.
    """
    height, width = label.shape
    x, y = point
    r = int(math.ceil(radius))
    row0, row1 = max(0, int(round(y)) - r), min(height, int(round(y)) + r + 1)
    col0, col1 = max(0, int(round(x)) - r), min(width, int(round(x)) + r + 1)
    if row0 >= row1 or col0 >= col1:
        return np.zeros((0, 5))
    rows, cols = np.mgrid[row0:row1, col0:col1]
    near = (label.confidence[row0:row1, col0:col1] > 0) & (
        (cols - x) ** 2 + (rows - y) ** 2 <= radius**2
    )
    out = []
    for row, col in zip(rows[near], cols[near], strict=True):
        widths = float(label.width[row, col])
        if label.any_angle[row, col]:
            out.append([col, row, pred_angle, widths, jaw_px])
        for angle in label.angles[:, row, col]:
            if np.isfinite(angle):
                out.append([col, row, float(angle), widths, jaw_px])
    return np.array(out, dtype=np.float64).reshape(-1, 5)


def grasp_is_correct(
    grasp: TriangleGrasp, truth: GroundTruth, settings: MetricSettings = MetricSettings()
) -> bool:
    """Whether one predicted grasp matches some ground-truth rectangle of ``truth``."""
    mode = settings.angle_mode or ("directional" if truth.directional else "symmetric")
    pred = prediction_rectangle(grasp, settings.jaw)
    rects = np.asarray(truth.rectangles, dtype=np.float64).reshape(-1, 5)
    if len(rects) == 0 and truth.label is not None:
        rects = rectangles_from_label(
            truth.label, (grasp.x, grasp.y), settings.label_radius, grasp.theta, pred[4]
        )
    if len(rects) == 0:
        return False
    threshold = math.radians(settings.angle_threshold_deg)
    close = np.asarray(angle_difference(pred[2], rects[:, 2], mode)).reshape(-1) < threshold
    return any(
        rectangle_iou(pred, rect, settings.iou) > settings.iou_threshold for rect in rects[close]
    )


def rank_grasps(grasps: Sequence[TriangleGrasp]) -> list[TriangleGrasp]:
    """Grasps sorted by descending score (stable; grasps without score keep their order last)."""
    return sorted(grasps, key=lambda g: -(g.score if g.score is not None else -math.inf))


def evaluate_predictions(
    predictions: Mapping[str, Sequence[TriangleGrasp]],
    ground_truth: Mapping[str, GroundTruth],
    settings: MetricSettings = MetricSettings(),
) -> dict:
    """Score predictions of many images against their ground truth.

    An image is correct when any of its ``top_k`` highest-scoring grasps is correct; an image
    without prediction counts as a failure, and so does an image without any ground-truth grasp
    (counted in ``num_empty_ground_truth`` and named in ``empty_ground_truth``, since no
    prediction can be right there). Predictions for unknown image ids are ignored and counted.
    Returns ``{"accuracy", "num_images", "num_correct", "per_image", "settings",
    "num_missing_predictions", "num_unknown_predictions", "num_empty_ground_truth",
    "empty_ground_truth"}``.
    """
    per_image: dict[str, bool] = {}
    missing = 0
    empty = [image_id for image_id, truth in ground_truth.items() if not has_grasps(truth)]
    for image_id, truth in ground_truth.items():
        grasps = rank_grasps(predictions.get(image_id, []))[: settings.top_k]
        if image_id not in predictions or not grasps:
            missing += image_id not in predictions
            per_image[image_id] = False
            continue
        per_image[image_id] = any(grasp_is_correct(g, truth, settings) for g in grasps)
    num_correct = sum(per_image.values())
    resolved = asdict(settings)
    if resolved["angle_mode"] is None:
        directional = {t.directional for t in ground_truth.values()}
        resolved["angle_mode"] = "directional" if directional == {True} else "symmetric"
        if len(directional) > 1:
            resolved["angle_mode"] = "per-image (mixed ground truth)"
    return {
        "accuracy": num_correct / len(per_image) if per_image else 0.0,
        "num_images": len(per_image),
        "num_correct": num_correct,
        "per_image": per_image,
        "settings": resolved,
        "num_missing_predictions": missing,
        "num_unknown_predictions": len(set(predictions) - set(ground_truth)),
        "num_empty_ground_truth": len(empty),
        "empty_ground_truth": empty,
    }


def has_grasps(truth: GroundTruth) -> bool:
    """Whether ``truth`` holds any ground-truth grasp (a rectangle or a labelled pixel)."""
    if len(np.asarray(truth.rectangles).reshape(-1, 5)):
        return True
    return truth.label is not None and truth.label.num_pixels > 0


def result_warnings(result: dict, data: str) -> list[str]:
    """The lines every report prints beside the score when something did not count as usual."""
    lines = []
    if result["num_missing_predictions"]:
        count = result["num_missing_predictions"]
        lines.append(f"{count} images had no prediction (counted as failures)")
    if result.get("num_empty_ground_truth"):
        count, ids = result["num_empty_ground_truth"], result["empty_ground_truth"]
        lines.append(
            f"{count} images of {data} have no ground-truth grasp (counted as failures), "
            f"e.g. {ids[:3]}"
        )
    if result.get("num_dropped_ground_truth"):
        lines.append(
            f"{result['num_dropped_ground_truth']} ground-truth rectangles of {data} were "
            "dropped (NaN coordinates)"
        )
    if result.get("num_dropped_predictions"):
        lines.append(
            f"{result['num_dropped_predictions']} predicted grasps were dropped (non-finite)"
        )
    return lines


def format_result(result: dict) -> str:
    """One line: accuracy, counts and every metric setting that changes the number."""
    s = result["settings"]
    return (
        f"accuracy {100 * result['accuracy']:.2f}% ({result['num_correct']}/{result['num_images']} images)"
        f"  angle<{s['angle_threshold_deg']:g}deg {s['angle_mode']}, IoU>{s['iou_threshold']:g} {s['iou']},"
        f" jaw={s['jaw']}, top-{s['top_k']}"
    )
