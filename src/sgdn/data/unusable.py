"""Ground truth a loader cannot use, dropped and counted, never silently.

A rectangle ``[x, y, angle, opening, jaw]`` (pixels, ``x`` = column, ``y`` = row) of zero area
(``opening`` or ``jaw`` <= 0), or one whose corners all lie outside the image, would be scored
as a failure and trained as an empty target; an image whose label file is missing would be
left out of the set. The loaders drop or leave them out, count each kind and warn once per
dataset with :func:`warn_dropped`.
"""

from __future__ import annotations

import warnings
from collections import Counter
from pathlib import Path

import numpy as np

from sgdn.geometry import rectangle_corners_array


def image_size_of(path: Path) -> tuple[int, int] | None:
    """``(height, width)`` from an image file's header (not decoded), or None when the file is
    missing or unreadable (the loader names it when the image is read)."""
    from PIL import Image

    try:
        with Image.open(path) as img:
            width, height = img.size
    except Exception:  # PIL raises many types for files that are no image; read later
        return None
    return height, width


def usable_rectangles(
    rects: np.ndarray, image_size: tuple[int, int] | None, counts: Counter
) -> np.ndarray:
    """``rects`` ``(N, 5)`` without those of zero area and, when ``image_size`` ``(height,
    width)`` is known, those wholly outside the image; ``counts`` gains each kind dropped."""
    rects = np.asarray(rects, np.float64).reshape(-1, 5)
    if not len(rects):
        return rects
    flat = (rects[:, 3] <= 0) | (rects[:, 4] <= 0)
    outside = np.zeros(len(rects), bool)
    if image_size is not None:
        corners = rectangle_corners_array(rects)  # [N, 4, 2] as (x, y)
        height, width = image_size
        low, high = corners.min(axis=1), corners.max(axis=1)
        outside = (high[:, 0] < 0) | (high[:, 1] < 0) | (low[:, 0] > width - 1)
        outside |= low[:, 1] > height - 1
    counts["of zero area"] += int(np.count_nonzero(flat))
    counts["wholly outside the image"] += int(np.count_nonzero(outside & ~flat))
    return rects[~(flat | outside)]


def warn_dropped(root: Path, counts: Counter, missing_labels: list[str], label_file: str) -> None:
    """One warning per dataset counting the rectangles dropped by kind and the images left out
    for want of their ``label_file`` (the first few named)."""
    parts = [f"{n} rectangle(s) {kind}" for kind, n in sorted(counts.items()) if n]
    if parts:
        warnings.warn(f"{root}: dropped {', '.join(parts)}", stacklevel=3)
    if missing_labels:
        named = ", ".join(missing_labels[:3]) + (", ..." if len(missing_labels) > 3 else "")
        warnings.warn(
            f"{root}: left out {len(missing_labels)} image(s) without their {label_file} "
            f"({named}): add the label file, or move the image out of the folder",
            stacklevel=3,
        )
