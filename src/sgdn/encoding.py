"""Encode and decode of the network's targets, side by side (paper section III-B).

This module is the one home of the constants shared by labels, losses and post-processing:

* width: the triangle height in pixels is scaled by ``1 / WIDTH_SCALE`` (150, the paper's
  constant) for training, and multiplied back when decoding predictions;
* angle: ``theta`` in ``[0, 2*pi)`` is quantised into ``k`` classes. Class ``i`` is centred on
  ``i * 2*pi / k`` and covers ``[(i - 0.5), (i + 0.5)) * 2*pi / k`` (with wrap-around), so
  ``angle_to_bin(bin_to_angle(i, k), k) == i`` and the round-trip error is at most ``pi / k``.

Compact training targets (the contract between the data pipeline and the loss) are a dict of
tensors for a batch of ``B`` images of ``H x W`` pixels:

* ``"image"``: ``uint8 [B, 3, H, W]``, RGB;
* ``"confidence"``: ``uint8 [B, H, W]``, 1 on grasp pixels, 0 elsewhere;
* ``"angles"``: ``float16 [B, S, H, W]``, up to ``S`` label angles per pixel in radians in
  ``[0, 2*pi)``; unused slots are NaN (one direction: 1 slot, two directions: 2 slots, ...);
* ``"any_angle"``: ``bool [B, H, W]``, pixels where every direction works (round objects);
* ``"width"``: ``float16 [B, H, W]``, the grasp width (triangle height) in **pixels**.

At 320 x 320 with ``S = 4`` that is 1.5 MB per sample; the ``k``-class multi-hot angle target
is only built on the device by :func:`expand_angle_targets`.
"""

from __future__ import annotations

import math
import sys
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import torch

WIDTH_SCALE = 150.0
"""Width scale of the paper: targets are ``width_px / WIDTH_SCALE``."""

MAX_ANGLES_PER_PIXEL = 4
"""Angle slots ``S`` per pixel in the compact targets."""


def encode_width(width_px):
    """Pixels to the network's width target (``width_px / 150``); numpy, torch or float."""
    return width_px / WIDTH_SCALE


def decode_width(encoded):
    """The network's width output back to pixels (``encoded * 150``)."""
    return encoded * WIDTH_SCALE


def _is_tensor(value) -> bool:
    """Whether ``value`` is a torch tensor, without importing torch (a value cannot be one
    before torch is imported; the command line builds its parser without it)."""
    torch = sys.modules.get("torch")
    return torch is not None and isinstance(value, torch.Tensor)


def _check_bins(num_bins: int) -> None:
    if int(num_bins) != num_bins or num_bins < 2:
        raise ValueError(f"the number of angle classes must be an integer >= 2, got {num_bins}")


def angle_to_bin(theta, num_bins: int):
    """Angle class of ``theta`` (radians, any range; wrapped into ``[0, 2*pi)``).

    Works on floats, numpy arrays and torch tensors; NaN input gives an undefined index, so
    mask NaN before calling.
    """
    _check_bins(num_bins)
    scale = num_bins / (2.0 * math.pi)
    if _is_tensor(theta):
        import torch

        return torch.remainder(torch.round(theta.float() * scale), num_bins).long()
    index = np.mod(np.round(np.asarray(theta, dtype=np.float64) * scale), num_bins).astype(np.int64)
    return int(index) if np.ndim(index) == 0 else index


def bin_to_angle(index, num_bins: int):
    """Centre angle in ``[0, 2*pi)`` of class ``index``; the inverse of :func:`angle_to_bin`."""
    _check_bins(num_bins)
    step = 2.0 * math.pi / num_bins
    if _is_tensor(index):
        import torch

        return torch.remainder(index, num_bins).to(torch.float32) * step
    out = np.mod(np.asarray(index), num_bins) * step
    return float(out) if np.ndim(out) == 0 else out


def expand_angle_targets(
    angles: torch.Tensor, any_angle: torch.Tensor, num_bins: int
) -> torch.Tensor:
    """Multi-hot angle targets ``float32 [B, k, H, W]`` from compact labels, on their device.

    ``angles`` is ``[B, S, H, W]`` (radians, NaN = empty slot), ``any_angle`` is ``[B, H, W]``.
    Every class of an angle present at a pixel is 1; pixels with ``any_angle`` get all ones.
    """
    import torch

    if angles.dim() != 4:
        raise ValueError(f"angles must be [B, S, H, W], got shape {tuple(angles.shape)}")
    batch, slots, height, width = angles.shape
    valid = ~torch.isnan(angles)
    bins = angle_to_bin(torch.nan_to_num(angles.float(), nan=0.0), num_bins)
    target = torch.zeros(batch, num_bins, height, width, device=angles.device)
    target.scatter_add_(1, bins, valid.float())
    target.clamp_(max=1.0)
    target.masked_fill_(any_angle.bool().unsqueeze(1), 1.0)
    return target
