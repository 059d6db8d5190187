"""The SGDN network (paper section IV): DeepLabv3+ feature extractor -> grasp predictor.

Input: float32 images ``[B, 3, H, W]``, RGB, values in ``[0, 1]``; ImageNet mean/std
normalisation happens inside the model. ``H`` and ``W`` are multiples of 16.
Output: :class:`GraspOutputs` at the input size (see its docstring).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn
from torchvision.models.segmentation.deeplabv3 import ASPP

from sgdn.model.backbones import Backbone

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
SIZE_MULTIPLE = 16


class GraspOutputs(NamedTuple):
    """The network's three per-pixel predictions, all at the input size ``H x W``.

    * ``confidence``: logits ``float [B, 2, H, W]``; softmax over dim 1, channel 1 = graspable.
    * ``angle``: logits ``float [B, k, H, W]``; sigmoid per class (multi-label), class ``i``
      centred on ``i * 2*pi / k`` (see :mod:`sgdn.encoding`).
    * ``width``: ``float [B, 1, H, W]``, encoded width (pixels / 150, :func:`decode_width`).
    """

    confidence: torch.Tensor
    angle: torch.Tensor
    width: torch.Tensor


def check_input_size(height: int, width: int) -> None:
    """Reject sizes that are not multiples of 16, naming the nearest valid size."""
    if height % SIZE_MULTIPLE or width % SIZE_MULTIPLE or height <= 0 or width <= 0:
        near = [
            max(SIZE_MULTIPLE, SIZE_MULTIPLE * round(v / SIZE_MULTIPLE)) for v in (height, width)
        ]
        raise ValueError(
            f"input height and width must be multiples of {SIZE_MULTIPLE}, got {height}x{width}; "
            f"the nearest valid size is {near[0]}x{near[1]} (resize or pad to it)"
        )


class GraspFeatureExtractor(nn.Module):
    """DeepLabv3+ without its last convolution and upsampling (paper Fig. 5a).

    Backbone deep features -> torchvision's ASPP (atrous rates + image pooling,
    ``aspp_channels``) -> bilinear upsampling to stride 4, concatenated with a 1x1 projection of
    the stride-4 backbone features to ``low_level_channels``. Output ``[B, out_channels, H/4,
    W/4]`` with ``out_channels = aspp_channels + low_level_channels`` (256 + 48 = 304).
    """

    def __init__(
        self,
        backbone: Backbone,
        aspp_rates: tuple[int, ...] = (6, 12, 18),
        aspp_channels: int = 256,
        low_level_channels: int = 48,
    ):
        super().__init__()
        self.backbone = backbone
        self.aspp = ASPP(backbone.out_channels, list(aspp_rates), aspp_channels)
        self.low_level = nn.Sequential(
            nn.Conv2d(backbone.low_channels, low_level_channels, 1, bias=False),
            nn.BatchNorm2d(low_level_channels),
            nn.ReLU(inplace=True),
        )
        self.out_channels = aspp_channels + low_level_channels
        self.reduction = 4

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        taps = self.backbone(x)
        low = self.low_level(taps["low"])
        context = self.aspp(taps["out"])
        context = F.interpolate(context, size=low.shape[-2:], mode="bilinear", align_corners=False)
        return torch.cat([context, low], dim=1)


def _head(in_channels: int, hidden: int, out_channels: int, scale: int) -> nn.Sequential:
    """Two 3x3 convolutions and a x``scale`` bilinear upsampling (one predictor component)."""
    return nn.Sequential(
        nn.Conv2d(in_channels, hidden, 3, padding=1, bias=False),
        nn.BatchNorm2d(hidden),
        nn.ReLU(inplace=True),
        nn.Conv2d(hidden, out_channels, 3, padding=1),
        nn.Upsample(scale_factor=scale, mode="bilinear", align_corners=False),
    )


class GraspPredictor(nn.Module):
    """Confidence (2), angle (k) and width (1) heads on the extractor's maps (paper IV-A)."""

    def __init__(self, in_channels: int, num_angle_bins: int, hidden: int = 256, scale: int = 4):
        super().__init__()
        self.confidence = _head(in_channels, hidden, 2, scale)
        self.angle = _head(in_channels, hidden, num_angle_bins, scale)
        self.width = _head(in_channels, hidden, 1, scale)
        self.out_channels = {"confidence": 2, "angle": num_angle_bins, "width": 1}

    def forward(self, features: torch.Tensor) -> GraspOutputs:
        return GraspOutputs(self.confidence(features), self.angle(features), self.width(features))


class SGDN(nn.Module):
    """Segmentation-based grasp detection network: ``forward(images) -> GraspOutputs``.

    ``images``: float32 ``[B, 3, H, W]``, RGB in ``[0, 1]``; H and W multiples of 16.
    """

    def __init__(self, features: GraspFeatureExtractor, predictor: GraspPredictor):
        super().__init__()
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1))
        self.features = features
        self.predictor = predictor
        self.num_angle_bins = predictor.out_channels["angle"]

    def forward(self, images: torch.Tensor) -> GraspOutputs:
        if images.dim() != 4 or images.shape[1] != 3:
            raise ValueError(f"images must be [B, 3, H, W] RGB, got shape {tuple(images.shape)}")
        check_input_size(int(images.shape[-2]), int(images.shape[-1]))
        normalised = (images - self.mean) / self.std
        return self.predictor(self.features(normalised))
