"""The SGDN network, its factory and its losses.

>>> from sgdn.config import ModelConfig
>>> model = build_model(ModelConfig(backbone="resnet18", num_angle_bins=36, input_size=64)).eval()
>>> out = model(torch.rand(1, 3, 64, 64))
>>> tuple(out.confidence.shape), tuple(out.angle.shape), tuple(out.width.shape)
((1, 2, 64, 64), (1, 36, 64, 64), (1, 1, 64, 64))
"""

from __future__ import annotations

import torch

from sgdn.config import ModelConfig
from sgdn.model.backbones import BACKBONES, PRETRAINED, Backbone, build_backbone
from sgdn.model.sgdn import (
    SGDN,
    GraspFeatureExtractor,
    GraspOutputs,
    GraspPredictor,
    check_input_size,
)


def build_model(cfg: ModelConfig) -> SGDN:
    """The one factory: an :class:`SGDN` from a :class:`~sgdn.config.ModelConfig`.

    Raises ``ValueError`` for an unknown backbone (listing the known ones), an input size that
    is not a multiple of 16 (naming the nearest valid one) or an unsupported output stride.
    """
    check_input_size(cfg.input_size, cfg.input_size)
    if cfg.num_angle_bins < 2:
        raise ValueError(f"model.num_angle_bins must be >= 2, got {cfg.num_angle_bins}")
    backbone = build_backbone(
        cfg.backbone, cfg.output_stride, cfg.pretrained, cfg.backbone_weights, cfg.frozen_stages
    )
    features = GraspFeatureExtractor(
        backbone, tuple(cfg.aspp_rates), cfg.aspp_channels, cfg.low_level_channels
    )
    predictor = GraspPredictor(features.out_channels, cfg.num_angle_bins, cfg.head_channels)
    return SGDN(features, predictor)


def count_parameters(model: torch.nn.Module) -> int:
    """Number of parameters (trainable or not; buffers excluded)."""
    return sum(p.numel() for p in model.parameters())


__all__ = [
    "BACKBONES",
    "PRETRAINED",
    "SGDN",
    "Backbone",
    "GraspFeatureExtractor",
    "GraspOutputs",
    "GraspPredictor",
    "build_backbone",
    "build_model",
    "check_input_size",
    "count_parameters",
]
