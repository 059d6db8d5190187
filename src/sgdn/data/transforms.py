"""Transforms that move image, depth, mask, label and rectangles together (paper section V-A).

Every transform is one 2x3 affine ``A`` (float64) mapping an original pixel ``(x, y)``
(x = column, y = row, pixel centres at integers, as in ``cv2.warpAffine``) to the output pixel
``A @ [x, y, 1]``. Angles are mapped through the linear part ``M`` of ``A``: a direction
``theta`` (unit vector ``(cos theta, -sin theta)``, counter-clockwise on screen) becomes the
direction of ``M @ (cos theta, -sin theta)``. So a rotation by ``+phi`` (counter-clockwise on
screen, like ``cv2.getRotationMatrix2D(center, +degrees(phi), s)``) maps ``theta`` to
``theta + phi``, and a horizontal flip maps ``theta`` to ``pi - theta``. Widths scale with the
length of ``M`` along the grasp direction.

* :func:`build_train_transform` (``AugmentConfig``): crop centred on the mean of the labelled
  grasp pixels (or the image centre), random rotation in ``[0, 2*pi)`` about the crop centre,
  random zoom about it, optional horizontal flip and colour jitter.
* :func:`build_eval_transform` never augments; its crop uses the image centre (``"center"``),
  an object-centred crop computed from the image alone (``"object"``,
  :func:`object_center`), or, only when asked, the label-centred crop of the field's public
  code (``"label"``, which leaks the label position into the test).

Labels are resampled with nearest neighbour, so every output label pixel carries exactly the
values of one source label pixel. Outside the original image: image and depth 0, no label.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from sgdn.data.sample import GraspLabel, Sample
from sgdn.geometry import TriangleGrasp, normalize_symmetric_angle

TWO_PI = 2.0 * math.pi
EvalCrop = Literal["center", "object", "label"]
EVAL_CROPS = ("center", "object", "label")


# --------------------------------------------------------------------------------------------
# Affine algebra


def similarity_affine(
    src_center: tuple[float, float],
    dst_center: tuple[float, float],
    angle: float = 0.0,
    scale: float = 1.0,
    hflip: bool = False,
) -> np.ndarray:
    """``2x3`` affine: optional mirror about ``src_center``'s column, then rotate by ``angle``
    (radians, counter-clockwise on screen) and scale about it, then move it to ``dst_center``.
    """
    cos, sin = math.cos(angle) * scale, math.sin(angle) * scale
    linear = np.array([[cos, sin], [-sin, cos]])  # cv2.getRotationMatrix2D's rotation
    if hflip:
        linear = linear @ np.diag([-1.0, 1.0])
    src = np.asarray(src_center, np.float64)
    offset = np.asarray(dst_center, np.float64) - linear @ src
    return np.hstack([linear, offset[:, None]])


def compose_affine(outer: np.ndarray, inner: np.ndarray) -> np.ndarray:
    """The affine applying ``inner`` first, then ``outer``."""
    return (np.vstack([outer, [0.0, 0.0, 1.0]]) @ np.vstack([inner, [0.0, 0.0, 1.0]]))[:2]


def invert_affine(affine: np.ndarray) -> np.ndarray:
    """Inverse of a ``2x3`` affine (maps network-input pixels back to original pixels)."""
    full = np.vstack([np.asarray(affine, np.float64), [0.0, 0.0, 1.0]])
    return np.linalg.inv(full)[:2]


def map_points(points: np.ndarray, affine: np.ndarray) -> np.ndarray:
    """Map ``(N, 2)`` points ``(x, y)`` through ``affine``."""
    pts = np.asarray(points, np.float64).reshape(-1, 2)
    affine = np.asarray(affine, np.float64)
    return pts @ affine[:, :2].T + affine[:, 2]


def map_angles(theta, affine: np.ndarray):
    """Map directions ``theta`` (radians, CCW on screen) through the affine's linear part.

    Returns angles in ``[0, 2*pi)`` (NaN stays NaN) and the length factor along each direction.
    """
    theta = np.asarray(theta, np.float64)
    linear = np.asarray(affine, np.float64)[:, :2]
    dx, dy = np.cos(theta), -np.sin(theta)
    mx = linear[0, 0] * dx + linear[0, 1] * dy
    my = linear[1, 0] * dx + linear[1, 1] * dy
    return np.mod(np.arctan2(-my, mx), TWO_PI), np.hypot(mx, my)


def map_grasp(grasp: TriangleGrasp, affine: np.ndarray) -> TriangleGrasp:
    """A triangle grasp mapped through ``affine``: centre, direction, width and base.

    Use ``map_grasp(g, invert_affine(sample.affine))`` to bring a prediction made on the
    network input back to original-image pixels.
    """
    ((x, y),) = map_points(np.array([[grasp.x, grasp.y]]), affine)
    theta, stretch = map_angles(grasp.theta, affine)
    _, stretch_base = map_angles(grasp.theta + math.pi / 2.0, affine)
    return TriangleGrasp(
        float(x),
        float(y),
        float(theta),
        float(grasp.width * stretch),
        base=float(grasp.base * stretch_base),
        score=grasp.score,
    )


def map_rectangles(rects: np.ndarray, affine: np.ndarray, directional: bool) -> np.ndarray:
    """``(N, 5)`` rectangles ``[x, y, angle, opening, jaw]`` mapped through ``affine``.

    Symmetric (parallel-jaw) angles are wrapped into ``[-pi/2, pi/2)``, directional ones into
    ``[0, 2*pi)``.
    """
    rects = np.asarray(rects, np.float64).reshape(-1, 5)
    if len(rects) == 0:
        return rects.copy()
    out = np.empty_like(rects)
    out[:, :2] = map_points(rects[:, :2], affine)
    angle, stretch = map_angles(rects[:, 2], affine)
    _, stretch_jaw = map_angles(rects[:, 2] + math.pi / 2.0, affine)
    if not directional:
        angle = np.array([normalize_symmetric_angle(a) for a in angle])
    out[:, 2] = angle
    out[:, 3] = rects[:, 3] * stretch
    out[:, 4] = rects[:, 4] * stretch_jaw
    return out


# --------------------------------------------------------------------------------------------
# Warping arrays


def _out_shape(size) -> tuple[int, int]:
    if isinstance(size, int | np.integer):
        return int(size), int(size)
    height, width = size
    return int(height), int(width)


def warp_image(image: np.ndarray, affine: np.ndarray, size, nearest: bool = False) -> np.ndarray:
    """Warp an ``[H, W(, C)]`` array to ``size`` (int: square, or ``(height, width)``).

    Bilinear unless ``nearest``; outside the source the output is 0.
    """
    import cv2

    height, width = _out_shape(size)
    flags = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    return cv2.warpAffine(
        image,
        np.asarray(affine, np.float64),
        (width, height),
        flags=flags,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0,
    )


def _source_pixels(affine: np.ndarray, src_shape, size, window=None):
    """Nearest source pixel of every output pixel, and whether it is inside the source.

    ``window = (r0, r1, c0, c1)`` restricts this to output rows ``r0:r1`` and columns
    ``c0:c1`` (same values as the full computation there).
    """
    height, width = _out_shape(size)
    r0, r1, c0, c1 = (0, height, 0, width) if window is None else window
    inverse = invert_affine(affine)
    cols, rows = np.meshgrid(np.arange(c0, c1, dtype=np.float64), np.arange(r0, r1))
    src_x = np.rint(inverse[0, 0] * cols + inverse[0, 1] * rows + inverse[0, 2]).astype(np.int64)
    src_y = np.rint(inverse[1, 0] * cols + inverse[1, 1] * rows + inverse[1, 2]).astype(np.int64)
    inside = (src_x >= 0) & (src_x < src_shape[1]) & (src_y >= 0) & (src_y < src_shape[0])
    return src_y, src_x, inside


def _nonzero_bounds(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """``(r0, r1, c0, c1)``, the bounding box (end exclusive) of the non-zero pixels, or None."""
    any_row = np.flatnonzero(mask.any(axis=1))
    if any_row.size == 0:
        return None
    any_col = np.flatnonzero(mask[any_row[0] : any_row[-1] + 1].any(axis=0))
    return int(any_row[0]), int(any_row[-1]) + 1, int(any_col[0]), int(any_col[-1]) + 1


def _label_window(label: GraspLabel, affine: np.ndarray, size) -> tuple[int, int, int, int] | None:
    """Output rows/columns ``(r0, r1, c0, c1)`` whose nearest source pixel can be labelled.

    An output pixel takes the source pixel nearest to its inverse image, so only outputs whose
    inverse image lies within half a pixel of the labelled bounding box can be on; the box is
    widened by a further pixel against rounding. None when nothing is labelled or in view.
    """
    bounds = _nonzero_bounds(label.confidence)
    if bounds is None:
        return None
    r0, r1, c0, c1 = bounds
    corners = np.array(
        [[c0 - 1.5, r0 - 1.5], [c1 + 0.5, r0 - 1.5], [c0 - 1.5, r1 + 0.5], [c1 + 0.5, r1 + 0.5]]
    )
    mapped = map_points(corners, affine)
    height, width = _out_shape(size)
    lo = np.floor(mapped.min(axis=0)).astype(np.int64)
    hi = np.ceil(mapped.max(axis=0)).astype(np.int64) + 1
    out_c0, out_r0 = max(0, int(lo[0])), max(0, int(lo[1]))
    out_c1, out_r1 = min(width, int(hi[0])), min(height, int(hi[1]))
    if out_r0 >= out_r1 or out_c0 >= out_c1:
        return None
    return out_r0, out_r1, out_c0, out_c1


def warp_label(label: GraspLabel, affine: np.ndarray, size) -> GraspLabel:
    """Nearest-neighbour warp of a label; angles rotate/mirror and widths scale with ``affine``."""
    height, width = _out_shape(size)
    out = GraspLabel.empty(height, width, label.angles.shape[0])
    window = _label_window(label, affine, (height, width))
    if window is None:
        return out
    src_y, src_x, inside = _source_pixels(affine, label.shape, (height, width), window)
    on = np.zeros(src_y.shape, bool)
    on[inside] = label.confidence[src_y[inside], src_x[inside]] > 0
    rows, cols = np.nonzero(on)
    sy, sx = src_y[on], src_x[on]
    rows += window[0]
    cols += window[2]
    out.confidence[rows, cols] = 1
    out.any_angle[rows, cols] = label.any_angle[sy, sx]
    angles = label.angles[:, sy, sx].astype(np.float64)  # [S, P]
    mapped, stretch = map_angles(angles, affine)
    out.angles[:, rows, cols] = np.where(np.isnan(angles), np.nan, mapped)
    # width scales along the grasp direction; for similarity transforms every direction agrees
    stretch = np.where(np.isnan(angles[0]), np.sqrt(abs(np.linalg.det(affine[:, :2]))), stretch[0])
    out.width[rows, cols] = label.width[sy, sx] * stretch
    return out


def _label_center(sample: Sample) -> tuple[float, float] | None:
    """Mean ``(x, y)`` of the labelled grasp pixels, else of the rectangle centres."""
    if sample.label is not None and sample.label.num_pixels:
        # the means of the non-zero pixels' columns and rows, from per-row/column counts
        # (exact integer sums, so the same floats as averaging the coordinates)
        confidence = sample.label.confidence
        bounds = _nonzero_bounds(confidence)
        r0, r1, c0, c1 = bounds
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


def _clamp_center(center, image_shape, size, scale) -> tuple[float, float]:
    """Keep a crop of ``size`` (output pixels) inside the image when the image is larger."""
    height, width = image_shape[:2]
    half = (np.array(_out_shape(size)[::-1], np.float64) - 1) / 2.0 / scale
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
        center = _clamp_center(object_center(image), image.shape, size, scale)
    elif crop == "label":
        if sample is None:
            raise ValueError("crop='label' needs the sample (its label or rectangles)")
        found = _label_center(sample)
        if found is None:
            raise ValueError(f"crop='label': sample {sample.image_id} has no label or rectangles")
        center = _clamp_center(found, image.shape, size, scale)
    else:
        raise ValueError(f"eval crop must be one of {EVAL_CROPS}, got {crop!r}")
    out_h, out_w = _out_shape(size)
    return similarity_affine(center, ((out_w - 1) / 2.0, (out_h - 1) / 2.0), 0.0, scale)


def apply_affine(sample: Sample, affine: np.ndarray, size) -> Sample:
    """Warp every field of ``sample`` with ``affine`` into a ``size`` output (see module doc)."""
    label = sample.label
    return replace(
        sample,
        image=warp_image(sample.image, affine, size),
        depth=None if sample.depth is None else warp_image(sample.depth, affine, size),
        mask=None if sample.mask is None else warp_image(sample.mask, affine, size, nearest=True),
        rectangles=map_rectangles(sample.rectangles, affine, sample.directional),
        negative_rectangles=map_rectangles(sample.negative_rectangles, affine, sample.directional),
        label=None if label is None else warp_label(label, affine, size),
        affine=affine if sample.affine is None else compose_affine(affine, sample.affine),
    )


# --------------------------------------------------------------------------------------------
# Train and eval pipelines


@dataclass(frozen=True)
class AugmentConfig:
    """Online augmentation for training (paper section V-A); evaluation never augments."""

    crop_size: int = 320  # network input side; the paper crops 320 x 320 from Cornell's 640 x 480
    rotate: bool = True  # random angle in [0, 2*pi): the direction is learnt, so all of them
    zoom_range: tuple[float, float] = (0.9, 1.1)  # random zoom about the crop centre
    hflip: bool = False  # mirrors angles too (theta -> pi - theta); off in the paper
    color_jitter: float = 0.0  # max relative brightness / contrast / saturation change
    center: str = "label"  # "label": mean of grasp pixels (paper); "image": image centre
    translate_px: float = 0.0  # random shift of the crop centre, so grasps are not always central
    scale: float = 1.0  # fixed resize before augmenting (e.g. 0.3125 for 1024 px Jacquard)

    def __post_init__(self) -> None:
        if self.crop_size < 1:
            raise ValueError(f"crop_size must be >= 1, got {self.crop_size}")
        lo, hi = self.zoom_range
        if not 0 < lo <= hi:
            raise ValueError(
                f"zoom_range must be (lo, hi) with 0 < lo <= hi, got {self.zoom_range}"
            )
        if self.center not in ("label", "image"):
            raise ValueError(f"center must be 'label' or 'image', got {self.center!r}")
        if self.color_jitter < 0 or self.scale <= 0:
            raise ValueError("color_jitter must be >= 0 and scale > 0")


def color_jitter(image: np.ndarray, strength: float, rng: np.random.Generator) -> np.ndarray:
    """Random brightness, contrast and saturation factors in ``[1 - s, 1 + s]`` (uint8 RGB)."""
    if strength <= 0:
        return image
    img = image.astype(np.float32)
    brightness, contrast, saturation = rng.uniform(1 - strength, 1 + strength, size=3)
    gray = img @ np.array([0.299, 0.587, 0.114], np.float32)
    img = gray[..., None] + (img - gray[..., None]) * saturation
    img = (img - gray.mean()) * contrast + gray.mean()
    return np.clip(img * brightness, 0, 255).astype(np.uint8)


class TrainTransform:
    """``transform(sample, rng) -> Sample``: the random training augmentation of a config."""

    def __init__(self, cfg: AugmentConfig) -> None:
        self.cfg = cfg

    def affine(self, sample: Sample, rng: np.random.Generator) -> np.ndarray:
        cfg = self.cfg
        image = sample.image
        center = _label_center(sample) if cfg.center == "label" else None
        if center is None:
            center = ((image.shape[1] - 1) / 2.0, (image.shape[0] - 1) / 2.0)
        if cfg.translate_px:
            center = tuple(np.asarray(center) + rng.uniform(-cfg.translate_px, cfg.translate_px, 2))
        angle = float(rng.uniform(0.0, TWO_PI)) if cfg.rotate else 0.0
        zoom = float(rng.uniform(*cfg.zoom_range))
        flip = bool(cfg.hflip and rng.random() < 0.5)
        out_center = ((cfg.crop_size - 1) / 2.0, (cfg.crop_size - 1) / 2.0)
        return similarity_affine(center, out_center, angle, zoom * cfg.scale, flip)

    def __call__(self, sample: Sample, rng: np.random.Generator | None = None) -> Sample:
        rng = np.random.default_rng() if rng is None else rng
        out = apply_affine(sample, self.affine(sample, rng), self.cfg.crop_size)
        if self.cfg.color_jitter:
            out = replace(out, image=color_jitter(out.image, self.cfg.color_jitter, rng))
        return out


class EvalTransform:
    """``transform(sample, rng=None) -> Sample``: deterministic crop (see :func:`eval_affine`)."""

    def __init__(self, size: int, crop: str = "center", scale: float = 1.0) -> None:
        if crop not in EVAL_CROPS:
            raise ValueError(f"eval crop must be one of {EVAL_CROPS}, got {crop!r}")
        self.size, self.crop, self.scale = int(size), crop, float(scale)

    def __call__(self, sample: Sample, rng: np.random.Generator | None = None) -> Sample:
        affine = eval_affine(sample.image, self.size, self.crop, self.scale, sample=sample)
        return apply_affine(sample, affine, self.size)


def build_train_transform(cfg: AugmentConfig) -> TrainTransform:
    """The training pipeline of ``cfg`` (random rotation, zoom, flip, jitter)."""
    return TrainTransform(cfg)


def build_eval_transform(size: int, crop: str = "center", scale: float = 1.0) -> EvalTransform:
    """The evaluation pipeline: a ``size`` crop, never augmented (``crop`` in EVAL_CROPS)."""
    return EvalTransform(size, crop, scale)
