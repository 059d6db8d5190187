"""The SGDN losses (paper section IV-B), one named term each.

* ``confidence``: softmax cross-entropy of the 2-class logits against ``confidence`` (0/1),
  over every pixel, optionally weighting the graspable class by ``positive_weight``;
* ``angle``: sigmoid (multi-label) cross-entropy of the ``k`` angle logits against the
  multi-hot target expanded on the device by :func:`sgdn.encoding.expand_angle_targets`;
  mean over classes and the covered pixels (``angle_pixels``: grasp pixels or all);
* ``width``: mean squared error of the width output against :func:`encode_width` of the
  width label (pixels / 150), over the covered pixels (``width_pixels``);
* ``direction``: where the label tells a direction from its opposite (angle class ``i`` and
  ``i + k/2`` of a grasp pixel have different targets: a one-way grasp), a 2-class cross-entropy
  between those two logits (a sigmoid of their difference), mean over such pairs. The angle
  term alone sees each class apart, and most grasp pixels are two-way, so a network learns to
  score both directions alike; this term asks which of the two is the grasp. Always reported;
  in the total with ``direction_weight`` (0 in the paper's loss);
* ``total``: ``confidence_weight * confidence + angle_weight * angle + width_weight * width
  + direction_weight * direction``.

A term whose pixel set is empty in the batch (no grasp pixel) is 0 and still carries a
gradient graph, so every step back-propagates the same structure.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
import torch.nn.functional as F
from torch import nn

from sgdn.config import LossConfig
from sgdn.encoding import encode_width, expand_angle_targets
from sgdn.model.sgdn import GraspOutputs

LOSS_TERMS = ("confidence", "angle", "width", "direction", "total")


def _masked_mean(values: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """Mean of ``values [B, C, H, W]`` over channels and the pixels where ``mask [B, H, W]``."""
    if mask is None:
        return values.mean()
    weights = mask.unsqueeze(1).to(values.dtype)
    count = weights.sum() * values.shape[1]
    return (values * weights).sum() / count.clamp(min=1.0)


def direction_loss(angle_logits: torch.Tensor, angle_target: torch.Tensor,
                   pixels: torch.Tensor) -> torch.Tensor:  # fmt: skip
    """The ``direction`` term (module docstring): ``angle_logits`` and the multi-hot
    ``angle_target`` ``[B, k, H, W]`` (``k`` even), at the ``pixels [B, H, W]`` covered."""
    half = angle_target.shape[1] // 2
    ahead, behind = angle_target[:, :half], angle_target[:, half:]
    pairs = (ahead != behind) & pixels.unsqueeze(1)
    contrast = angle_logits[:, :half] - angle_logits[:, half:]  # > 0: class i over i + k/2
    losses = F.binary_cross_entropy_with_logits(contrast, ahead, reduction="none")
    weights = pairs.to(losses.dtype)
    return (losses * weights).sum() / weights.sum().clamp(min=1.0)


class SGDNLoss(nn.Module):
    """``forward(outputs, targets) -> {"confidence", "angle", "width", "direction", "total"}``
    (scalars).

    ``targets`` follows the compact contract of :mod:`sgdn.encoding` (``confidence uint8
    [B, H, W]``, ``angles float16 [B, S, H, W]``, ``any_angle bool [B, H, W]``, ``width float16
    [B, H, W]`` in pixels) at the output size; losses are computed in float32.
    """

    def __init__(self, cfg: LossConfig, num_angle_bins: int):
        super().__init__()
        if num_angle_bins % 2 and cfg.direction_weight > 0:
            raise ValueError(
                f"loss.direction_weight pairs angle class i with i + k/2: k must be even, got "
                f"{num_angle_bins} (model.num_angle_bins)"
            )
        self.cfg = cfg
        self.num_angle_bins = num_angle_bins
        self.register_buffer(
            "class_weights", torch.tensor([1.0, float(cfg.positive_weight)]), persistent=False
        )

    def _confidence_loss(self, logits: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        """Class-weighted softmax cross-entropy, its mean over the pixels (weighted as
        ``F.cross_entropy`` weighs them)."""
        losses = F.cross_entropy(logits, labels, weight=self.class_weights, reduction="none")
        weights = self.class_weights[labels]
        return losses.sum() / weights.sum().clamp(min=1e-12)

    def forward(
        self, outputs: GraspOutputs, targets: Mapping[str, torch.Tensor]
    ) -> dict[str, torch.Tensor]:
        labels = targets["confidence"].long()  # 0 or 1
        grasp = labels == 1
        if outputs.confidence.shape[-2:] != grasp.shape[-2:]:
            raise ValueError(
                f"outputs are {tuple(outputs.confidence.shape[-2:])} pixels but targets are "
                f"{tuple(grasp.shape[-2:])}: both must be at the network input size"
            )
        confidence = self._confidence_loss(outputs.confidence.float(), labels)
        angle_target = expand_angle_targets(
            targets["angles"], targets["any_angle"], self.num_angle_bins
        )
        angle_logits = outputs.angle.float()
        angle_bce = F.binary_cross_entropy_with_logits(angle_logits, angle_target, reduction="none")
        angle = _masked_mean(angle_bce, grasp if self.cfg.angle_pixels == "grasp" else None)
        if self.num_angle_bins % 2:  # no opposite class: nothing to tell apart
            direction = angle_logits.sum() * 0.0
        else:
            direction = direction_loss(angle_logits, angle_target, grasp)
        width_target = encode_width(torch.nan_to_num(targets["width"].float())).unsqueeze(1)
        width_se = (outputs.width.float() - width_target).square()
        width = _masked_mean(width_se, grasp if self.cfg.width_pixels == "grasp" else None)
        total = (
            self.cfg.confidence_weight * confidence
            + self.cfg.angle_weight * angle
            + self.cfg.width_weight * width
            + self.cfg.direction_weight * direction
        )
        return {
            "confidence": confidence, "angle": angle, "width": width, "direction": direction,
            "total": total,
        }  # fmt: skip


def check_finite(terms: Mapping[str, torch.Tensor], where: str = "") -> None:
    """Raise ``FloatingPointError`` naming the first non-finite loss term."""
    for name in LOSS_TERMS:
        value = terms.get(name)
        if value is not None and not torch.isfinite(value).all():
            raise FloatingPointError(
                f"non-finite {name} loss ({float(value)}){' ' + where if where else ''}; "
                f"training stopped (lower train.lr, check the labels of this batch)"
            )
