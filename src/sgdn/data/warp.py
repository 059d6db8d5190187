"""Warping images and labels through an affine (:mod:`sgdn.data.affine`), together.

Images and depth are resampled bilinearly, masks and labels with nearest neighbour, so every
output label pixel carries exactly the values of one source label pixel, its angles mapped and
its width scaled by the affine. Outside the original image: image and depth 0, no label.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sgdn.data.affine import compose_affine, invert_affine, map_angles, map_points, map_rectangles
from sgdn.data.sample import GraspLabel, Sample


def output_shape(size) -> tuple[int, int]:
    """``(height, width)`` of an output ``size``: an int (square) or ``(height, width)``."""
    if isinstance(size, int | np.integer):
        return int(size), int(size)
    height, width = size
    return int(height), int(width)


def warp_image(image: np.ndarray, affine: np.ndarray, size, nearest: bool = False) -> np.ndarray:
    """Warp an ``[H, W(, C)]`` array to ``size`` (int: square, or ``(height, width)``).

    Bilinear unless ``nearest``; outside the source the output is 0.
    """
    import cv2

    height, width = output_shape(size)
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
    height, width = output_shape(size)
    r0, r1, c0, c1 = (0, height, 0, width) if window is None else window
    inverse = invert_affine(affine)
    cols, rows = np.meshgrid(np.arange(c0, c1, dtype=np.float64), np.arange(r0, r1))
    src_x = np.rint(inverse[0, 0] * cols + inverse[0, 1] * rows + inverse[0, 2]).astype(np.int64)
    src_y = np.rint(inverse[1, 0] * cols + inverse[1, 1] * rows + inverse[1, 2]).astype(np.int64)
    inside = (src_x >= 0) & (src_x < src_shape[1]) & (src_y >= 0) & (src_y < src_shape[0])
    return src_y, src_x, inside


def _label_window(label: GraspLabel, affine: np.ndarray, size) -> tuple[int, int, int, int] | None:
    """Output rows/columns ``(r0, r1, c0, c1)`` whose nearest source pixel can be labelled.

    An output pixel takes the source pixel nearest to its inverse image, so only outputs whose
    inverse image lies within half a pixel of the labelled bounding box can be on; the box is
    widened by a further pixel against rounding. None when nothing is labelled or in view.
    """
    bounds = label.bounds()
    if bounds is None:
        return None
    r0, r1, c0, c1 = bounds
    corners = np.array(
        [[c0 - 1.5, r0 - 1.5], [c1 + 0.5, r0 - 1.5], [c0 - 1.5, r1 + 0.5], [c1 + 0.5, r1 + 0.5]]
    )
    mapped = map_points(corners, affine)
    height, width = output_shape(size)
    lo = np.floor(mapped.min(axis=0)).astype(np.int64)
    hi = np.ceil(mapped.max(axis=0)).astype(np.int64) + 1
    out_c0, out_r0 = max(0, int(lo[0])), max(0, int(lo[1]))
    out_c1, out_r1 = min(width, int(hi[0])), min(height, int(hi[1]))
    if out_r0 >= out_r1 or out_c0 >= out_c1:
        return None
    return out_r0, out_r1, out_c0, out_c1


def warp_label(label: GraspLabel, affine: np.ndarray, size) -> GraspLabel:
    """Nearest-neighbour warp of a label; angles rotate/mirror and widths scale with ``affine``."""
    height, width = output_shape(size)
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
