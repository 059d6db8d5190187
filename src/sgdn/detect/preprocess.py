"""The detector's first stage: images to a network batch, with the affines that map back.

Each image is cropped and resized to the network input with the evaluation transform (a
label-free crop, :func:`sgdn.data.crops.eval_affine`): the ``affine`` of each image is the
``2 x 3`` map from its original pixels (``x`` = column, ``y`` = row) to network-input pixels.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from sgdn.data.crops import TableForeground, eval_affine, table_foreground
from sgdn.data.warp import warp_image
from sgdn.detect.results import DetectRequest


def eval_scale(cfg: Any) -> float:
    """The evaluation resize of an experiment, the one its validation used
    (``data.augment.scale``: 1.0 for the paper's 320 px crops of Cornell)."""
    return float(cfg.data.augment.scale)


@dataclass(frozen=True)
class InputCrop:
    """How an image becomes a network input: an ``size x size`` window of ``size / scale``
    original pixels (after a resize to ``long_side`` when set) placed by ``crop``
    (``"center"`` or ``"object"``, :data:`sgdn.config.CROPS`)."""

    size: int
    crop: str = "center"
    scale: float = 1.0
    long_side: int | None = None

    @classmethod
    def from_config(cls, cfg: Any) -> InputCrop:
        """The crop an experiment's validation used: ``model.input_size``, ``detect.crop``,
        ``data.augment.scale`` and ``data.augment.long_side``."""
        size, long_side = cfg.model.input_size, cfg.data.augment.long_side
        return cls(int(size), cfg.detect.crop, eval_scale(cfg), long_side)

    def affine(self, image: np.ndarray, depth=None, foreground=None, pixel_scale=None):
        """The ``2 x 3`` float64 map of ``image``'s pixels to the network input; ``depth``
        (metres) helps the ``"object"`` crop find the table, ``foreground`` is its
        :func:`~sgdn.data.crops.table_foreground` where the caller has found it already;
        ``pixel_scale`` the image's, when known (:func:`~sgdn.data.crops.image_scale`)."""
        affine = eval_affine(
            image, self.size, self.crop, self.scale, depth=depth, long_side=self.long_side,
            foreground=foreground, pixel_scale=pixel_scale,
        )  # fmt: skip
        return np.asarray(affine, np.float64)


def network_inputs(
    images: Sequence[np.ndarray],
    crop: InputCrop,
    device: torch.device,
    depths: Sequence[np.ndarray | None] | None = None,
    foregrounds: Sequence[TableForeground | None] | None = None,
    pixel_scales: Sequence[float | None] | None = None,
) -> tuple[torch.Tensor, list[np.ndarray]]:
    """RGB ``uint8 [H, W, 3]`` images as a float batch ``[B, 3, S, S]`` in [0, 1] on
    ``device``, and their affines (original -> input pixels, :meth:`InputCrop.affine`)."""
    depths = [None] * len(images) if depths is None else list(depths)
    foregrounds = [None] * len(images) if foregrounds is None else list(foregrounds)
    scales = [None] * len(images) if pixel_scales is None else list(pixel_scales)
    affines, warped = [], []
    for image, depth, found, pixel_scale in zip(images, depths, foregrounds, scales, strict=True):
        affine = crop.affine(image, depth, found, pixel_scale)
        affines.append(affine)
        warped.append(warp_image(image, affine, crop.size))
    batch = torch.from_numpy(np.stack(warped)).to(device).permute(0, 3, 1, 2)
    return batch.float().div_(255.0), affines


def request_foreground(request: DetectRequest, crop: str) -> TableForeground | None:
    """The table foreground of a request's depth, when the ``object`` crop needs it and the
    depth has the image's size; openings cleared from depth reuse it. Otherwise None: the
    openings then find it themselves, only where there are grasps to widen (found once in
    post-processing when candidates are checked too)."""
    depth = request.depth
    if depth is None or crop != "object":
        return None
    if np.shape(depth)[:2] != request.rgb.shape[:2]:
        return None
    return table_foreground(depth)


def depth_list(depth: Any, count: int, single: bool) -> list[np.ndarray | None]:
    """``detect``'s ``depth`` argument as one map (or None) per image."""
    if depth is None:
        return [None] * count
    if single:
        return [np.asarray(depth)]
    if isinstance(depth, np.ndarray) and depth.ndim == 3:
        depth = list(depth)
    if not isinstance(depth, list | tuple) or len(depth) != count:
        raise ValueError(f"a batch of {count} images needs a list of {count} depth maps")
    return [None if d is None else np.asarray(d) for d in depth]
