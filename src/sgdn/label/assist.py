"""The labelling assistants: proposals a person corrects instead of drawing from nothing.

* geometric: the geometric labeller (:func:`sgdn.data.labeller.label_from_mask`) on the image's
  mask and/or depth, as a painted base layer (:func:`geometric_proposal`); the mask and depth
  come from ``--data`` or from files beside the image (:func:`files_beside`);
* model: a detector's best grasps as editable grasps (:func:`model_proposal`).

A proposal is ``{"base": label text}`` or ``{"items": [...]}``, with a ``"message"``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from sgdn.gripper import GripperPixels
from sgdn.label.document import LabelDocument, grasps_from_detection, label_text_of
from sgdn.label.errors import LabelError

ASSIST_TOP_K = 10
MASK_NAMES = ("{}mask.png", "{}_mask.png")  # Cornell-style, Jacquard-style
DEPTH_NAMES = ("{}d.tiff", "{}_perfect_depth.tiff")


def files_beside(image: Path, image_id: str, shape) -> tuple[Any, Any, str]:
    """``(mask, depth, names)`` of the files beside ``image`` (:data:`MASK_NAMES`,
    :data:`DEPTH_NAMES`; None where missing); :class:`LabelError` 422 when one is not the
    image's ``(H, W)`` ``shape``."""
    import cv2

    folder = image.parent
    mask = depth = None
    names = []
    for name in (pattern.format(image_id) for pattern in MASK_NAMES):
        if (folder / name).is_file():
            mask = cv2.imread(str(folder / name), cv2.IMREAD_UNCHANGED)
            names.append(name)
            break
    for name in (pattern.format(image_id) for pattern in DEPTH_NAMES):
        if (folder / name).is_file():
            from sgdn.data.jacquard import read_depth_tiff

            depth = read_depth_tiff(folder / name)
            names.append(name)
            break
    for array, what in ((mask, "mask"), (depth, "depth")):
        if array is not None and tuple(array.shape[:2]) != tuple(shape):
            raise LabelError(422, f"the {what} of {image_id} is not the image's size")
    if mask is not None and mask.ndim == 3:
        mask = mask[..., 0]
    return mask, depth, " and ".join(names)


def geometric_proposal(
    image_id: str,
    mask: np.ndarray | None,
    depth: np.ndarray | None,
    source: str,
    gripper: GripperPixels,
) -> dict[str, Any]:
    """The geometric labeller's label of the image (from ``source``) as a base layer."""
    from sgdn.data.labeller import label_from_mask

    if mask is None and depth is None:
        raise LabelError(
            422,
            f"the geometric labeller needs a mask or depth for {image_id}: put "
            f"{image_id}mask.png (object ids, 0 = background) or {image_id}d.tiff "
            "(float32 metres) beside the image, or give --data with masks or depth",
        )
    label, _ = label_from_mask(mask, depth, gripper)
    return {
        "base": label_text_of(label),
        "message": f"geometric labeller: {label.num_pixels} grasp pixels from {source}",
    }


def model_proposal(detector: Any, image: Path, base_px: float) -> dict[str, Any]:
    """The detector's best :data:`ASSIST_TOP_K` grasps of ``image`` as editable grasps."""
    detection = detector.detect(str(image), top_k=ASSIST_TOP_K)
    grasps = grasps_from_detection(detection, base_px)
    return {
        "items": LabelDocument(None, list(grasps)).as_dict()["items"],
        "message": f"model: {len(grasps)} detected grasps (top {ASSIST_TOP_K}) to correct",
    }
