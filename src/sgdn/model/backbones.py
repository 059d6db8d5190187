"""Backbones by name: torchvision classifiers cut into stride-4 and deep feature taps.

Every entry of :data:`BACKBONES` builds a :class:`Backbone` whose ``forward(x)`` returns
``{"low": [B, low_channels, H/4, W/4], "out": [B, out_channels, H/s, W/s]}`` with ``s`` the
output stride (16: the last stage atrous, as in DeepLabv3+; 8: the last two stages atrous).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch
import torchvision
from torch import nn
from torchvision.models._utils import IntermediateLayerGetter


@dataclass(frozen=True)
class BackboneSpec:
    """How to cut one torchvision classifier: its taps and their channels."""

    build: Callable[[int], nn.Module]  # output_stride -> classifier with atrous stages
    low_layer: str  # module name of the stride-4 tap
    out_layer: str  # module name of the deep tap
    low_channels: int
    out_channels: int
    output_strides: tuple[int, ...]
    features_attr: str | None = None  # tap inside this child (mobilenet: "features")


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


BACKBONES: dict[str, BackboneSpec] = {
    "resnet18": BackboneSpec(_resnet("resnet18", False), "layer1", "layer4", 64, 512, (8, 16)),
    "resnet34": BackboneSpec(_resnet("resnet34", False), "layer1", "layer4", 64, 512, (8, 16)),
    "resnet50": BackboneSpec(_resnet("resnet50", True), "layer1", "layer4", 256, 2048, (8, 16)),
    "resnet101": BackboneSpec(_resnet("resnet101", True), "layer1", "layer4", 256, 2048, (8, 16)),
    "mobilenet_v3_large": BackboneSpec(_mobilenet, "3", "16", 24, 960, (16,), "features"),
}
"""Known backbones; ``build_backbone`` raises an error listing these names for any other."""


class Backbone(nn.Module):
    """A classifier cut at two taps: ``forward(x) -> {"low": stride 4, "out": deep}``."""

    def __init__(self, body: nn.Module, low_channels: int, out_channels: int, stride: int):
        super().__init__()
        self.body = body
        self.low_channels = low_channels
        self.out_channels = out_channels
        self.output_stride = stride

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        return self.body(x)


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


def _load_local_weights(path: str | Path) -> dict[str, torch.Tensor]:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"backbone weights file {path} does not exist")
    state = torch.load(path, map_location="cpu", weights_only=True)
    if isinstance(state, dict) and "model" in state and isinstance(state["model"], dict):
        state = state["model"]
    if not isinstance(state, dict):
        raise ValueError(f"{path}: expected a state dict (parameter name -> tensor)")
    return state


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


def build_backbone(
    name: str,
    output_stride: int = 16,
    pretrained: str | None = None,
    weights_file: str | Path | None = None,
) -> Backbone:
    """The backbone called ``name`` (a key of :data:`BACKBONES`) at ``output_stride``.

    ``pretrained="imagenet"`` loads torchvision's ImageNet weights; ``weights_file`` loads a
    local torchvision state dict instead (it wins when both are given). Default: random init.
    """
    if name not in BACKBONES:
        raise ValueError(f"unknown backbone {name!r}; known backbones: {sorted(BACKBONES)}")
    spec = BACKBONES[name]
    if output_stride not in spec.output_strides:
        raise ValueError(
            f"backbone {name} supports output stride {list(spec.output_strides)}, "
            f"got {output_stride}"
        )
    if pretrained not in (None, "imagenet", "none"):
        raise ValueError(f"pretrained must be 'imagenet' or None, got {pretrained!r}")
    classifier = spec.build(output_stride)
    if weights_file is not None:
        _load_into(classifier, _load_local_weights(weights_file), str(weights_file))
    elif pretrained == "imagenet":
        _load_into(classifier, imagenet_state_dict(name), f"torchvision {name} weights")
    source = getattr(classifier, spec.features_attr) if spec.features_attr else classifier
    body = IntermediateLayerGetter(source, {spec.low_layer: "low", spec.out_layer: "out"})
    return Backbone(body, spec.low_channels, spec.out_channels, output_stride)
