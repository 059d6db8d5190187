"""Backbones by name: ImageNet classifiers cut into stride-4 and deep feature taps.

Every entry of :data:`BACKBONES` builds a :class:`Backbone` whose ``forward(x)`` returns
``{"low": [B, low_channels, H/4, W/4], "out": [B, out_channels, H/s, W/s]}`` with ``s`` the
output stride (16: the last stage atrous, as in DeepLabv3+; 8: the last two stages atrous;
32: none). torchvision builds the ResNets and MobileNetV3 (ImageNet weights:
``pretrained="imagenet"``, downloaded once); timm builds EfficientNet-Lite0 (ImageNet weights:
``pretrained="efficientnet-lite0"``, from an installed package, offline).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

import torch
import torchvision
from torch import nn
from torchvision.models._utils import IntermediateLayerGetter

from sgdn.model import efficientnet
from sgdn.model.weights import read_state_dict

StateDict = dict[str, torch.Tensor]


@dataclass(frozen=True)
class BackboneSpec:
    """How to build one classifier, fill it with weights and cut it at its two taps."""

    build: Callable[[int], nn.Module]  # output_stride -> network (atrous stages), random init
    taps: Callable[[nn.Module], nn.Module]  # that network -> module returning {"low", "out"}
    low_channels: int
    out_channels: int
    output_strides: tuple[int, ...]
    pretrained: str  # the model.pretrained value naming its ImageNet weights
    imagenet_weights: Callable[[], StateDict]  # those weights, in the network's naming
    load: Callable[[nn.Module, StateDict, str], None]  # fill the network; errors name the fix
    # Parameter-name prefixes of the taps module, stage by stage from the input: stage 0 is the
    # stem; model.frozen_stages = n freezes the stem and the first n - 1 stages after it
    stages: tuple[tuple[str, ...], ...] = ()


def _dilate_basic_layer(layer: nn.Sequential, dilation: int) -> None:
    """Turn a stride-2 stage of BasicBlocks into a stride-1 atrous stage (in place).

    torchvision's BasicBlock refuses ``dilation > 1``, so resnet18/34 are dilated by hand: the
    first block keeps its receptive field (dilation ``max(1, dilation // 2)``), later blocks use
    ``dilation``, the convention of torchvision's Bottleneck path.
    """
    for index, block in enumerate(layer):
        first = max(1, dilation // 2) if index == 0 else dilation
        for conv, rate in ((block.conv1, first), (block.conv2, dilation)):
            conv.stride, conv.dilation, conv.padding = (1, 1), (rate, rate), (rate, rate)
        if block.downsample is not None:
            block.downsample[0].stride = (1, 1)


def _resnet(name: str, bottleneck: bool) -> Callable[[int], nn.Module]:
    def build(output_stride: int) -> nn.Module:
        dilate = [False, output_stride == 8, True]
        factory = getattr(torchvision.models, name)
        if bottleneck:
            return factory(weights=None, replace_stride_with_dilation=dilate)
        model = factory(weights=None)
        if output_stride == 8:
            _dilate_basic_layer(model.layer3, 2)
            _dilate_basic_layer(model.layer4, 4)
        else:
            _dilate_basic_layer(model.layer4, 2)
        return model

    return build


def _mobilenet(output_stride: int) -> nn.Module:
    # dilated=True makes the last (stride-32) stage atrous: output stride 16.
    return torchvision.models.mobilenet_v3_large(weights=None, dilated=True)


def imagenet_state_dict(name: str) -> dict[str, torch.Tensor]:
    """torchvision's ImageNet weights of classifier ``name`` through its own API (cached).

    Downloads once into torch's hub cache; offline, raises an error saying how to pass a local
    file (``model.backbone_weights`` / ``--backbone-weights FILE``) instead.
    """
    weights = torchvision.models.get_model_weights(name).DEFAULT
    try:
        return weights.get_state_dict(progress=True)
    except (OSError, RuntimeError) as error:  # URLError is an OSError
        raise RuntimeError(
            f"could not obtain torchvision's ImageNet weights {weights} for {name} ({error}). "
            f"Offline, copy the file {Path(weights.url).name} from a machine with internet "
            f"(it is cached in ~/.cache/torch/hub/checkpoints/) and pass it with "
            f"--backbone-weights FILE (config: model.backbone_weights)"
        ) from error


def _load_into(classifier: nn.Module, state: dict[str, torch.Tensor], source: str) -> None:
    """Load a classifier state dict, ignoring its classification layers (fc / classifier)."""
    state = {k: v for k, v in state.items() if not k.startswith(("fc.", "classifier."))}
    try:
        result = classifier.load_state_dict(state, strict=False)
    except RuntimeError as error:  # shape mismatches
        raise ValueError(f"{source} does not match the backbone: {error}") from error
    missing = [k for k in result.missing_keys if not k.startswith(("fc.", "classifier."))]
    if missing or result.unexpected_keys:
        raise ValueError(
            f"{source} does not match the backbone: {len(missing)} missing key(s) "
            f"(e.g. {missing[:3]}), {len(result.unexpected_keys)} unexpected key(s) "
            f"(e.g. {result.unexpected_keys[:3]})"
        )


def _cut(
    low_layer: str, out_layer: str, child: str | None = None
) -> Callable[[nn.Module], nn.Module]:
    """Taps of a torchvision classifier by module name (inside ``child`` where given)."""

    def taps(classifier: nn.Module) -> nn.Module:
        source = getattr(classifier, child) if child else classifier
        return IntermediateLayerGetter(source, {low_layer: "low", out_layer: "out"})

    return taps


def _torchvision(
    name: str,
    build: Callable[[int], nn.Module],
    taps: Callable[[nn.Module], nn.Module],
    channels: tuple[int, int],
    output_strides: tuple[int, ...],
) -> BackboneSpec:
    """A torchvision classifier ``name``: ImageNet weights ``pretrained="imagenet"``."""
    low_channels, out_channels = channels
    weights = partial(imagenet_state_dict, name)
    return BackboneSpec(
        build, taps, low_channels, out_channels, output_strides, "imagenet", weights, _load_into
    )


def _resnet_spec(name: str, bottleneck: bool) -> BackboneSpec:
    channels = (256, 2048) if bottleneck else (64, 512)
    spec = _torchvision(
        name, _resnet(name, bottleneck), _cut("layer1", "layer4"), channels, (8, 16)
    )
    stages = (("conv1", "bn1"), ("layer1",), ("layer2",), ("layer3",), ("layer4",))
    return replace(spec, stages=stages)


_LITE0_STAGES = (("features.conv_stem", "features.bn1"),) + tuple(
    (f"features.blocks.{i}",) for i in range(len(efficientnet.LITE0_STAGE_DEPTHS))
)


BACKBONES: dict[str, BackboneSpec] = {
    "resnet18": _resnet_spec("resnet18", bottleneck=False),
    "resnet34": _resnet_spec("resnet34", bottleneck=False),
    "resnet50": _resnet_spec("resnet50", bottleneck=True),
    "resnet101": _resnet_spec("resnet101", bottleneck=True),
    "mobilenet_v3_large": _torchvision(
        "mobilenet_v3_large", _mobilenet, _cut("3", "16", "features"), (24, 960), (16,)
    ),
    "efficientnet_lite0": BackboneSpec(
        efficientnet.build_lite0_features,
        efficientnet.FeatureTaps,
        efficientnet.LITE0_LOW_CHANNELS,
        efficientnet.LITE0_OUT_CHANNELS,
        efficientnet.LITE0_OUTPUT_STRIDES,
        pretrained=efficientnet.LITE0_WEIGHTS,
        imagenet_weights=efficientnet.lite0_state_dict,
        load=efficientnet.load_lite0_backbone,
        stages=_LITE0_STAGES,
    ),
}
"""Known backbones; ``build_backbone`` raises an error listing these names for any other."""

PRETRAINED = {spec.pretrained for spec in BACKBONES.values()}
"""Valid ``model.pretrained`` values besides None / "none": "imagenet", "efficientnet-lite0"."""


class Backbone(nn.Module):
    """A classifier cut at two taps: ``forward(x) -> {"low": stride 4, "out": deep}``.

    ``frozen`` names parameter prefixes of ``body`` that do not train: their weights need no
    gradient and their batch norms keep their (ImageNet) statistics in training mode too, so
    little data cannot wear the pretrained features away, and backward stops early.
    """

    def __init__(
        self,
        body: nn.Module,
        low_channels: int,
        out_channels: int,
        stride: int,
        frozen: tuple[str, ...] = (),
    ):
        super().__init__()
        self.body = body
        self.low_channels = low_channels
        self.out_channels = out_channels
        self.output_stride = stride
        self.frozen = tuple(frozen)
        for name, parameter in body.named_parameters():
            if name.startswith(self.frozen):
                parameter.requires_grad_(False)

    def train(self, mode: bool = True) -> Backbone:
        super().train(mode)
        if self.frozen:
            for name, module in self.body.named_modules():
                if name.startswith(self.frozen) and isinstance(
                    module, nn.modules.batchnorm._BatchNorm
                ):
                    module.eval()
        return self

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        return self.body(x)


def build_backbone(
    name: str,
    output_stride: int = 16,
    pretrained: str | None = None,
    weights_file: str | Path | None = None,
    frozen_stages: int = 0,
) -> Backbone:
    """The backbone called ``name`` (a key of :data:`BACKBONES`) at ``output_stride``.

    ``pretrained``: the backbone's ImageNet weights by their :data:`PRETRAINED` name
    ("imagenet" for torchvision's ResNets and MobileNetV3, downloaded once; "efficientnet-lite0"
    for ``efficientnet_lite0``, from an installed package). ``weights_file`` loads a local state
    dict instead (it wins when both are given). Default: random init. ``frozen_stages``
    freezes the stem and the stages after it, from the input (:class:`Backbone`).
    """
    if name not in BACKBONES:
        raise ValueError(f"unknown backbone {name!r}; known backbones: {sorted(BACKBONES)}")
    spec = BACKBONES[name]
    if output_stride not in spec.output_strides:
        raise ValueError(
            f"backbone {name} supports output stride {list(spec.output_strides)}, "
            f"got {output_stride}"
        )
    pretrained = None if pretrained == "none" else pretrained
    _check_pretrained(name, spec, pretrained)
    network = spec.build(output_stride)
    if weights_file is not None:
        spec.load(network, read_state_dict(weights_file), str(weights_file))
    elif pretrained is not None:
        spec.load(network, spec.imagenet_weights(), f"{pretrained} weights of {name}")
    if not 0 <= frozen_stages <= len(spec.stages):
        raise ValueError(
            f"backbone {name} has {len(spec.stages)} stages (the stem first): "
            f"model.frozen_stages must be 0..{len(spec.stages)}, got {frozen_stages}"
        )
    frozen = tuple(p for stage in spec.stages[:frozen_stages] for p in stage)
    taps = spec.taps(network)
    return Backbone(taps, spec.low_channels, spec.out_channels, output_stride, frozen)


def _check_pretrained(name: str, spec: BackboneSpec, pretrained: str | None) -> None:
    if pretrained is None or pretrained == spec.pretrained:
        return
    if pretrained not in PRETRAINED:
        raise ValueError(
            f"model.pretrained must be one of {sorted(PRETRAINED)} or null, got {pretrained!r}"
        )
    others = sorted(n for n, s in BACKBONES.items() if s.pretrained == pretrained)
    raise ValueError(
        f"model.pretrained={pretrained} holds weights for the backbone(s) {others}, not {name}: "
        f"use model.pretrained={spec.pretrained} with {name}, or pick one of those backbones"
    )
