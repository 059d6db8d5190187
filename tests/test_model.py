"""The SGDN network: shapes, size of the paper model, factory errors, backbone weights."""

from __future__ import annotations

import pytest
import torch
import torchvision

from sgdn.config import ModelConfig
from sgdn.model import BACKBONES, GraspOutputs, build_model, count_parameters


def _tiny(**kwargs) -> ModelConfig:
    defaults = dict(backbone="resnet18", num_angle_bins=36, input_size=64)
    defaults.update(kwargs)
    return ModelConfig(**defaults)


@pytest.mark.parametrize("backbone", ["resnet18", "mobilenet_v3_large"])
def test_output_shapes_and_feature_maps(backbone):
    model = build_model(_tiny(backbone=backbone)).eval()
    images = torch.rand(2, 3, 64, 96)
    with torch.no_grad():
        features = model.features(images)
        out = model(images)
    assert isinstance(out, GraspOutputs)
    assert model.features.out_channels == 304
    assert tuple(features.shape) == (2, 304, 16, 24)  # stride 4
    assert tuple(out.confidence.shape) == (2, 2, 64, 96)
    assert tuple(out.angle.shape) == (2, 36, 64, 96)
    assert tuple(out.width.shape) == (2, 1, 64, 96)


def test_paper_model_has_about_60_million_parameters():
    model = build_model(ModelConfig())  # resnet101, k=120, output stride 16
    parameters = count_parameters(model)
    assert abs(parameters - 60e6) / 60e6 < 0.05, parameters
    assert model.num_angle_bins == 120
    assert model.features.out_channels == 304
    assert model.features.backbone.output_stride == 16
    # ResNet-101 (without fc) has 42.5M parameters; DeepLabv3+'s ASPP on 2048 maps ~15.5M.
    backbone = count_parameters(model.features.backbone)
    assert 42.0e6 < backbone < 43.0e6
    model.eval()
    with torch.inference_mode():  # the paper's input: 304 maps at 80 x 80, outputs at 320
        images = torch.rand(1, 3, 320, 320)
        features = model.features(images)
        outputs = model.predictor(features)
    assert tuple(features.shape) == (1, 304, 80, 80)
    assert tuple(outputs.confidence.shape) == (1, 2, 320, 320)
    assert tuple(outputs.angle.shape) == (1, 120, 320, 320)
    assert tuple(outputs.width.shape) == (1, 1, 320, 320)


@pytest.mark.parametrize("stride,expected", [(16, 4), (8, 8)])
def test_output_stride_of_basic_block_resnet(stride, expected):
    model = build_model(_tiny(output_stride=stride)).eval()
    with torch.no_grad():
        taps = model.features.backbone(torch.rand(1, 3, 64, 64))
    assert tuple(taps["low"].shape) == (1, 64, 16, 16)
    assert tuple(taps["out"].shape) == (1, 512, expected, expected)


def test_unknown_backbone_lists_known_names():
    with pytest.raises(ValueError) as info:
        build_model(_tiny(backbone="vgg16"))
    for name in BACKBONES:
        assert name in str(info.value)


def test_input_size_not_multiple_of_16_names_nearest():
    with pytest.raises(ValueError, match="96x96"):
        build_model(_tiny(input_size=100))
    model = build_model(_tiny()).eval()
    with pytest.raises(ValueError, match="64x80"):
        model(torch.rand(1, 3, 63, 81))


def test_normalisation_is_inside_the_model():
    model = build_model(_tiny()).eval()
    state = model.state_dict()
    assert torch.allclose(state["mean"].flatten(), torch.tensor([0.485, 0.456, 0.406]))
    assert torch.allclose(state["std"].flatten(), torch.tensor([0.229, 0.224, 0.225]))


def test_local_backbone_weights_file(tmp_path):
    reference = torchvision.models.resnet18(weights=None)
    path = tmp_path / "resnet18.pth"
    torch.save(reference.state_dict(), path)
    model = build_model(_tiny(backbone_weights=str(path)))
    loaded = model.features.backbone.body.conv1.weight
    assert torch.equal(loaded, reference.conv1.weight)
    assert not torch.equal(build_model(_tiny()).features.backbone.body.conv1.weight, loaded)
    torch.save({"conv1.weight": torch.zeros(1)}, tmp_path / "bad.pth")
    with pytest.raises(ValueError, match="does not match"):
        build_model(_tiny(backbone_weights=str(tmp_path / "bad.pth")))
    with pytest.raises(FileNotFoundError):
        build_model(_tiny(backbone_weights=str(tmp_path / "missing.pth")))


def test_imagenet_offline_message_says_how_to_pass_a_file(monkeypatch):
    def offline(self, *args, **kwargs):
        raise OSError("no network")

    monkeypatch.setattr(torchvision.models.WeightsEnum, "get_state_dict", offline)
    with pytest.raises(RuntimeError, match="--backbone-weights"):
        build_model(_tiny(pretrained="imagenet"))
