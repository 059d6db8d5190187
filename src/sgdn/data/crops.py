"""Where a crop goes: label-free evaluation crops, and the label-centred training crop.

* evaluation (:func:`eval_affine`) uses the image centre (``"center"``), an object-centred crop
  found from the image (and its depth, where there is depth) alone (``"object"``,
  :func:`object_center`: the table plane from depth, else the foreground against the dominant
  support colour), or, only when asked, the
  label-centred crop of the field's public code (``"label"``, which leaks the label position
  into the test);
* training crops are centred on the mean of the labelled grasp pixels (:func:`label_center`).

Pixels are ``(x, y)`` = (column, row); the affines map original to network-input pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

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


def object_center(
    image: np.ndarray,
    depth: np.ndarray | None = None,
    min_fraction: float = 0.0005,
    foreground: TableForeground | None = None,
) -> tuple[float, float]:
    """Object centre ``(x, y)`` estimated from the image alone (no label): label-free crops.

    The object is what stands on the support (the table): with ``depth`` (metres, ``[H, W]``)
    the pixels above the table plane (:func:`depth_foreground`), else the pixels that differ
    from the dominant support colour inside the support region (:func:`colour_foreground`).
    The centre is the area-weighted centroid of the foreground blobs that the support
    surrounds. Depth wins when it finds at least :data:`DEPTH_MIN_FRACTION` of the image; with
    less than ``min_fraction`` of the image found either way, the image centre. ``foreground``:
    :func:`table_foreground` of ``depth`` when the caller has it already (not found again).
    """
    height, width = image.shape[:2]
    found = None
    if foreground is not None and foreground.shape == (height, width):
        found = foreground.small, foreground.scales
    elif depth is not None and depth.shape[:2] == (height, width):
        found = _depth_mask(depth)
        found = None if found is None else found[:2]
    if found is None or np.count_nonzero(found[0]) < DEPTH_MIN_FRACTION * found[0].size:
        found = _colour_mask(image)  # no depth, or nothing clearly above the table
    mask, (sx, sy) = found
    rows, cols = np.nonzero(mask)
    if rows.size < max(1.0, min_fraction * mask.size):
        return (width - 1) / 2.0, (height - 1) / 2.0
    # the centroid of the small mask's pixel centres, in the image's pixels
    return float((cols.mean() + 0.5) / sx - 0.5), float((rows.mean() + 0.5) / sy - 0.5)


DEPTH_MIN_FRACTION = 0.003  # less found above the table (thin glasses, noise): use the colour
_WORK_SIDE = 256  # the foreground is found on a copy of about this many pixels a side


def _small(array: np.ndarray, interpolation: int) -> tuple[np.ndarray, tuple[float, float]]:
    """``array`` shrunk so its longer side is about :data:`_WORK_SIDE`, and the factors
    ``(x, y)`` of its size to the original's."""
    import cv2

    factor = min(1.0, _WORK_SIDE / max(array.shape[:2]))
    if factor == 1.0:
        return array, (1.0, 1.0)
    size = (max(1, round(array.shape[1] * factor)), max(1, round(array.shape[0] * factor)))
    scales = (size[0] / array.shape[1], size[1] / array.shape[0])
    return cv2.resize(array, size, interpolation=interpolation), scales


def _full_size(mask: np.ndarray, shape) -> np.ndarray:
    import cv2

    if mask.shape == tuple(shape[:2]):
        return mask
    return cv2.resize(mask.astype(np.uint8), (shape[1], shape[0]), cv2.INTER_NEAREST) > 0


def dominant_colour(image: np.ndarray) -> np.ndarray:
    """The support's colour: the median of the most populated cell of an 8 x 8 x 8 RGB grid
    (of two grids, the second shifted by half a cell, so a colour on a cell edge, or a
    lighting ramp across one, is not split in two)."""
    pixels = image.reshape(-1, image.shape[-1]).astype(np.int32)
    best, chosen = -1, None
    for shift in (0, 16):
        q = (pixels + shift) // 32
        cells = q[:, 0] * 81 + q[:, 1] * 9 + q[:, 2]
        counts = np.bincount(cells, minlength=729)
        if counts.max() > best:
            best, chosen = counts.max(), cells == counts.argmax()
    return np.median(pixels[chosen], axis=0)


def colour_foreground(
    image: np.ndarray, tolerance: tuple[float, float] = (20.0, 40.0)
) -> np.ndarray:
    """``bool [H, W]``: objects on the support, from RGB alone.

    The support is the largest connected region close to :func:`dominant_colour` (largest
    channel difference after a small blur below Otsu's threshold of the differences, clipped
    to ``tolerance`` grey levels); the foreground is what it surrounds inside its convex hull:
    regions of other colours whose border is mostly support (so the dark floor around a
    table, or a wall along an edge, is not taken for the object).
    """
    mask, _ = _colour_mask(image, tolerance)
    return _full_size(mask, image.shape)


def _colour_mask(image: np.ndarray, tolerance=(20.0, 40.0)):
    """:func:`colour_foreground` at the working size, and the factors to it."""
    import cv2

    img = image if image.ndim == 3 else np.repeat(image[..., None], 3, axis=2)
    small, scales = _small(img[..., :3], cv2.INTER_AREA)
    small = cv2.GaussianBlur(small, (3, 3), 0)
    colour = dominant_colour(small)
    diff = np.abs(small.astype(np.float32) - colour.astype(np.float32)).max(axis=2)
    otsu, _ = cv2.threshold(np.clip(diff, 0, 255).astype(np.uint8), 0, 255, cv2.THRESH_OTSU)
    support = (diff < np.clip(otsu, *tolerance)).astype(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(support, connectivity=4)
    if count < 2:
        return np.zeros(small.shape[:2], bool), scales
    table = labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    hull = np.zeros(table.shape, np.uint8)
    contours, _ = cv2.findContours(
        table.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
    )
    cv2.fillConvexPoly(hull, cv2.convexHull(np.concatenate(contours)), 1)
    return _surrounded(~table & (hull > 0), table), scales


def _surrounded(
    candidates: np.ndarray, support: np.ndarray, main_only: bool = True, share: float = 0.6
) -> np.ndarray:
    """The object among ``candidates``: the connected regions that touch no image border and
    whose 2-pixel outer ring is at least ``share`` ``support``. With ``main_only`` (colour
    foreground, which is noisier), after an opening (thin strips such as the gap between a
    table and a wall go), only the largest of them and the others within half its size of it
    (an object in several parts, e.g. glasses)."""
    import cv2

    mask = candidates.astype(np.uint8)
    if main_only:
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((5, 5), np.uint8))
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    height, width = candidates.shape
    kernel = np.ones((5, 5), np.uint8)
    accepted = []
    for k in range(1, count):
        x, y, w, h, area = stats[k]
        if area < 4 or x == 0 or y == 0 or x + w == width or y + h == height:
            continue
        y0, y1, x0, x1 = max(0, y - 3), min(height, y + h + 3), max(0, x - 3), min(width, x + w + 3)
        blob = (labels[y0:y1, x0:x1] == k).astype(np.uint8)
        ring = (cv2.dilate(blob, kernel) > 0) & (blob == 0)
        if support[y0:y1, x0:x1][ring].mean() >= share:
            accepted.append(k)
    keep = np.zeros(count, bool)
    if accepted and not main_only:
        keep[accepted] = True
    elif accepted:
        main = max(accepted, key=lambda k: stats[k, cv2.CC_STAT_AREA])
        x, y, w, h = stats[main, :4]
        reach = 0.5 * max(w, h)
        for k in accepted:
            kx, ky, kw, kh = stats[k, :4]
            gap_x = max(0, max(x, kx) - min(x + w, kx + kw))
            gap_y = max(0, max(y, ky) - min(y + h, ky + kh))
            keep[k] = max(gap_x, gap_y) <= reach
    return keep[labels]


def depth_foreground(depth: np.ndarray, height_m: float = 0.01) -> np.ndarray | None:
    """``bool [H, W]``: pixels at least ``height_m`` closer to the camera than the table.

    The table is a smooth surface of the depth image, ``depth = quadratic(x, y)`` (a plane seen
    obliquely is close to one in a depth or range image), fitted by least squares to every 4th
    valid depth (finite, > 0) and refitted on the pixels within 10, 5, 2 and 1 cm of it, so the
    objects and a floor beyond the table's edge drop out. Foreground: the regions above it that
    the table surrounds. None without enough valid depth.
    """
    found = table_foreground(depth, height_m)
    return None if found is None else found.full()


@dataclass(frozen=True)
class TableForeground:
    """:func:`depth_foreground` of one depth map, found once and shared by its users (the
    ``object`` crop, openings cleared from depth): ``small`` the mask at the working size,
    ``scales`` ``(x, y)`` its size over the depth's, ``shape`` the depth's ``(H, W)``;
    ``raised_small`` every pixel above the table at the working size, the regions the
    foreground leaves out too (walls and objects that touch the image border), when known."""

    small: np.ndarray
    scales: tuple[float, float]
    shape: tuple[int, int]
    raised_small: np.ndarray | None = None

    def full(self) -> np.ndarray:
        """The mask at the depth map's size, ``bool [H, W]``."""
        return _full_size(self.small, self.shape)

    def raised(self) -> np.ndarray:
        """Every pixel above the table at the depth map's size, ``bool [H, W]`` (the
        foreground's own pixels where ``raised_small`` is not known)."""
        raised = self.small if self.raised_small is None else self.raised_small
        return _full_size(raised, self.shape)


def table_foreground(depth: np.ndarray, height_m: float = 0.01) -> TableForeground | None:
    """The pixels above the table of ``depth`` (:func:`depth_foreground`), or None."""
    depth = np.asarray(depth, np.float32)
    found = _depth_mask(depth, height_m)
    if found is None:
        return None
    small, scales, raised = found
    return TableForeground(small, scales, depth.shape[:2], raised)


def _fit_surface(rows: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Least-squares coefficients of ``rows @ coef ~ values`` from the normal equations: a
    6 x 6 system instead of an SVD of the tall matrix (the centred quadratic in coordinates of
    [-0.5, 0.5] is well conditioned, so float64 gives the same fit), the SVD where it is not
    (condition number over 1e10: too few or collinear inliers)."""
    gram = rows.T @ rows
    if np.linalg.cond(gram) < 1e10:
        return np.linalg.solve(gram, rows.T @ values)
    return np.linalg.lstsq(rows, values, rcond=None)[0]


def _depth_mask(depth: np.ndarray, height_m: float = 0.01):
    """:func:`depth_foreground` at the working size, the factors to it and every pixel above the
    table at that size (:attr:`TableForeground.raised_small`), or None."""
    import cv2

    small, scales = _small(np.asarray(depth, np.float32), cv2.INTER_NEAREST)
    valid = np.isfinite(small) & (small > 0)
    if np.count_nonzero(valid) < 0.1 * small.size:
        return None
    rows, cols = np.mgrid[0 : small.shape[0], 0 : small.shape[1]].astype(np.float32)
    x, y = cols[valid] / small.shape[1] - 0.5, rows[valid] / small.shape[0] - 0.5
    design = np.stack([np.ones_like(x), x, y, x * x, y * y, x * y], axis=1)
    values = small[valid]
    fit_rows, fit_values = design[::4].astype(np.float64), values[::4].astype(np.float64)
    inliers = np.ones(fit_values.shape, bool)
    for tolerance in (0.1, 0.05, 0.02, 0.01):  # from everything down to the table alone
        if np.count_nonzero(inliers) < design.shape[1]:
            return None
        coef = _fit_surface(fit_rows[inliers], fit_values[inliers])
        inliers = np.abs(fit_values - fit_rows @ coef) < tolerance
    surface = design @ coef.astype(np.float32)
    above = np.zeros(small.shape, bool)
    above[valid] = values < surface - height_m
    table = np.zeros(small.shape, bool)
    table[valid] = np.abs(values - surface) < 0.01
    return _surrounded(above, table | ~valid, main_only=False), scales, above


def clamp_center(center, image_shape, size, scale) -> tuple[float, float]:
    """Keep a crop of ``size`` (output pixels) inside the image when the image is larger."""
    height, width = image_shape[:2]
    half = (np.array(output_shape(size)[::-1], np.float64) - 1) / 2.0 / scale
    out = []
    for value, extent, h in zip(center, (width, height), half, strict=True):
        lo, hi = h, extent - 1 - h
        out.append(float(np.clip(value, lo, hi)) if lo <= hi else (extent - 1) / 2.0)
    return out[0], out[1]


def image_scale(
    shape, scale: float = 1.0, long_side: int | None = None, pixel_scale: float | None = None
) -> float:
    """The resize factor of an image of ``shape`` (``(H, W, ...)``): ``scale``, times
    ``long_side / max(H, W)`` when ``long_side`` is given (so images of any size show objects
    at about the pixels of a ``long_side`` image: 640 for Cornell's 640 x 480, which then turns
    1024 px Jacquard scenes into 0.625 of their pixels). An image whose ``pixel_scale`` is
    known (objects at that many times their size in a 640 x 480 Cornell photo,
    :attr:`sgdn.data.sample.Sample.pixel_scale`) is brought to the reference instead:
    ``scale / pixel_scale``, whatever ``long_side`` says."""
    if pixel_scale is not None:
        if not pixel_scale > 0:
            raise ValueError(f"pixel_scale must be > 0 (e.g. @scale=0.7), got {pixel_scale}")
        return float(scale) / float(pixel_scale)
    if long_side is None:
        return float(scale)
    return float(scale) * float(long_side) / float(max(shape[:2]))


def eval_affine(
    image: np.ndarray,
    size: int,
    crop: str = "center",
    scale: float = 1.0,
    sample: Sample | None = None,
    depth: np.ndarray | None = None,
    long_side: int | None = None,
    foreground: TableForeground | None = None,
    pixel_scale: float | None = None,
) -> np.ndarray:
    """The evaluation affine (original pixel -> network-input pixel) for ``image``.

    ``crop``: ``"center"`` (image centre), ``"object"`` (:func:`object_center` of the image,
    and of ``depth`` where given: no label) or ``"label"`` (mean of the labelled pixels of
    ``sample``: only on explicit request, it uses the ground truth). The image is resized by
    :func:`image_scale` ``(image.shape, scale, long_side, pixel_scale)`` before cropping (e.g.
    0.3125 for 1024 px Jacquard images into 320; ``pixel_scale``: the image's, when known). No rotation, zoom or flip. ``foreground``: the depth's
    :func:`table_foreground` when the caller has found it already.
    """
    scale = image_scale(image.shape, scale, long_side, pixel_scale)
    if crop == "center":
        center = ((image.shape[1] - 1) / 2.0, (image.shape[0] - 1) / 2.0)
    elif crop == "object":
        found = object_center(image, depth, foreground=foreground)
        center = clamp_center(found, image.shape, size, scale)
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
