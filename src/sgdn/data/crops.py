"""Where a crop goes: label-free evaluation crops, and the label-centred training crop.

* evaluation (:func:`eval_affine`) uses the image centre (``"center"``), an object-centred crop
  found from the image alone (``"object"``, :func:`object_center`), or, only when asked, the
  label-centred crop of the field's public code (``"label"``, which leaks the label position
  into the test);
* training crops are centred on the mean of the labelled grasp pixels (:func:`label_center`).

Pixels are ``(x, y)`` = (column, row); the affines map original to network-input pixels.
"""

from __future__ import annotations

import numpy as np

from sgdn.data.affine import similarity_affine
from sgdn.data.sample import Sample
from sgdn.data.warp import output_shape

EVAL_CROPS = ("center", "object", "label")


def label_center(sample: Sample) -> tuple[float, float] | None:
    """Mean ``(x, y)`` of the labelled grasp pixels, else of the rectangle centres."""
    if sample.label is not None and sample.label.num_pixels:
        # the means of the non-zero pixels' columns and rows, from per-row/column counts
        # (exact integer sums, so the same floats as averaging the coordinates)
        confidence = sample.label.confidence
        r0, r1, c0, c1 = sample.label.bounds()
        on = confidence[r0:r1, c0:c1] != 0
        per_row = np.count_nonzero(on, axis=1).astype(np.int64)
        per_col = np.count_nonzero(on, axis=0).astype(np.int64)
        count = int(per_row.sum())
        sum_rows = int(per_row @ np.arange(r0, r1, dtype=np.int64))
        sum_cols = int(per_col @ np.arange(c0, c1, dtype=np.int64))
        return float(np.float64(sum_cols) / count), float(np.float64(sum_rows) / count)
    if len(sample.rectangles):
        centres = np.asarray(sample.rectangles)[:, :2]
        return float(centres[:, 0].mean()), float(centres[:, 1].mean())
    return None


def object_center(image: np.ndarray, min_fraction: float = 0.001) -> tuple[float, float]:
    """Object centre ``(x, y)`` estimated from the image alone (no label): label-free crops.

    The background colour is the median of a 4-pixel frame around the image; pixels differing
    from it by more than ``max(20, Otsu threshold)`` (largest channel difference, after a 5x5
    blur) are foreground, and their centroid is the centre. With less than ``min_fraction`` of
    foreground pixels the image centre is returned.
    """
    import cv2

    height, width = image.shape[:2]
    img = image if image.ndim == 3 else image[..., None]
    frame = np.concatenate(
        [
            img[:4].reshape(-1, img.shape[2]),
            img[-4:].reshape(-1, img.shape[2]),
            img[:, :4].reshape(-1, img.shape[2]),
            img[:, -4:].reshape(-1, img.shape[2]),
        ]
    )
    background = np.median(frame, axis=0)
    diff = np.abs(img.astype(np.float32) - background.astype(np.float32)).max(axis=2)
    diff = cv2.blur(np.clip(diff, 0, 255).astype(np.uint8), (5, 5))
    otsu, _ = cv2.threshold(diff, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    rows, cols = np.nonzero(diff > max(20.0, otsu))
    if rows.size < min_fraction * height * width:
        return (width - 1) / 2.0, (height - 1) / 2.0
    return float(cols.mean()), float(rows.mean())


def clamp_center(center, image_shape, size, scale) -> tuple[float, float]:
    """Keep a crop of ``size`` (output pixels) inside the image when the image is larger."""
    height, width = image_shape[:2]
    half = (np.array(output_shape(size)[::-1], np.float64) - 1) / 2.0 / scale
    out = []
    for value, extent, h in zip(center, (width, height), half, strict=True):
        lo, hi = h, extent - 1 - h
        out.append(float(np.clip(value, lo, hi)) if lo <= hi else (extent - 1) / 2.0)
    return out[0], out[1]


def eval_affine(
    image: np.ndarray,
    size: int,
    crop: str = "center",
    scale: float = 1.0,
    sample: Sample | None = None,
) -> np.ndarray:
    """The evaluation affine (original pixel -> network-input pixel) for ``image``.

    ``crop``: ``"center"`` (image centre), ``"object"`` (:func:`object_center`, image only) or
    ``"label"`` (mean of the labelled pixels of ``sample``: only on explicit request, it uses
    the ground truth). ``scale`` resizes before cropping (e.g. 0.3125 for 1024 px Jacquard
    images into 320). No rotation, zoom or flip.
    """
    if crop == "center":
        center = ((image.shape[1] - 1) / 2.0, (image.shape[0] - 1) / 2.0)
    elif crop == "object":
        center = clamp_center(object_center(image), image.shape, size, scale)
    elif crop == "label":
        if sample is None:
            raise ValueError("crop='label' needs the sample (its label or rectangles)")
        found = label_center(sample)
        if found is None:
            raise ValueError(f"crop='label': sample {sample.image_id} has no label or rectangles")
        center = clamp_center(found, image.shape, size, scale)
    else:
        raise ValueError(f"eval crop must be one of {EVAL_CROPS}, got {crop!r}")
    out_h, out_w = output_shape(size)
    return similarity_affine(center, ((out_w - 1) / 2.0, (out_h - 1) / 2.0), 0.0, scale)
