"""The efficientnet_lite0 backbone: timm's network, the installed ImageNet file, exact mapping.

The evidence tests read real Cornell photos from ../shared (skipped cleanly without it): the
whole pretrained classifier names the objects, and the backbone's pooled deep features tell
object kinds apart across objects far better than a random init does.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from sgdn.config import ModelConfig
from sgdn.io import read_number_lines
from sgdn.model import build_backbone, build_model, count_parameters
from sgdn.model import efficientnet as lite0
from sgdn.model.sgdn import IMAGENET_MEAN, IMAGENET_STD
from sgdn.model.weights import read_state_dict


@pytest.fixture(scope="module")
def file_state() -> dict[str, torch.Tensor]:
    """The installed file as it is stored (the EfficientNet-PyTorch naming)."""
    return read_state_dict(lite0.lite0_weights_path(), lite0.LITE0_SHA256_PREFIX)


@pytest.fixture(scope="module")
def pretrained_backbone():
    return build_backbone("efficientnet_lite0", 16, "efficientnet-lite0").eval()


def _small(**kwargs) -> ModelConfig:
    """cpu_small's widths on this backbone."""
    values = dict(backbone="efficientnet_lite0", num_angle_bins=36, input_size=64)
    values.update(aspp_channels=64, low_level_channels=16, head_channels=32, **kwargs)
    return ModelConfig(**values)


def test_file_maps_one_to_one_in_order_onto_timm(file_state):
    import timm

    reference = timm.create_model("efficientnet_lite0", pretrained=False).state_dict()
    renamed = lite0.to_timm_names(file_state, "file")
    assert len(file_state) == len(renamed) == len(reference) == 296
    assert list(renamed) == list(reference)  # same tensors, same order
    assert all(renamed[k].shape == reference[k].shape for k in reference)
    floats = sum(v.numel() for v in file_state.values() if v.is_floating_point())
    assert floats == 4_694_024  # 4.69 M: parameters and batch-norm statistics


@pytest.mark.parametrize(
    "file_key,backbone_key",
    [
        ("_conv_stem.weight", "conv_stem.weight"),
        ("_bn0.running_mean", "bn1.running_mean"),
        ("_blocks.0._project_conv.weight", "blocks.0.0.conv_pw.weight"),
        ("_blocks.5._depthwise_conv.weight", "blocks.3.0.conv_dw.weight"),
        ("_blocks.9._bn0.weight", "blocks.4.1.bn1.weight"),
        ("_blocks.15._bn2.running_var", "blocks.6.0.bn3.running_var"),
    ],
)
def test_backbone_holds_the_file_tensors_by_name(
    file_state, pretrained_backbone, file_key, backbone_key
):
    loaded = pretrained_backbone.body.features.state_dict()[backbone_key]
    assert torch.equal(loaded, file_state[file_key])


def test_backbone_weights_file_in_either_naming(tmp_path, file_state, pretrained_backbone):
    expected = pretrained_backbone.body.features.state_dict()
    for name, state in [("file", file_state), ("timm", lite0.to_timm_names(file_state, "f"))]:
        torch.save(state, tmp_path / f"{name}.pth")
        backbone = build_backbone("efficientnet_lite0", weights_file=tmp_path / f"{name}.pth")
        got = backbone.body.features.state_dict()
        assert all(torch.equal(got[k], expected[k]) for k in expected)


@pytest.mark.parametrize("stride,sizes", [(16, (64, 224, 320)), (8, (64,)), (32, (64,))])
def test_tap_shapes(stride, sizes):
    backbone = build_backbone("efficientnet_lite0", stride).eval()
    assert (backbone.low_channels, backbone.out_channels) == (24, 320)
    for size in sizes:
        with torch.no_grad():
            taps = backbone(torch.rand(1, 3, size, size))
        assert tuple(taps["low"].shape) == (1, 24, size // 4, size // 4)
        assert tuple(taps["out"].shape) == (1, 320, size // stride, size // stride)


def test_sgdn_with_efficientnet_lite0_runs():
    model = build_model(_small()).eval()
    with torch.no_grad():
        out = model(torch.rand(2, 3, 64, 96))
    assert tuple(out.confidence.shape) == (2, 2, 64, 96)
    assert tuple(out.angle.shape) == (2, 36, 64, 96)
    assert tuple(out.width.shape) == (2, 1, 64, 96)
    # backbone 2.96 M (the classifier's 4.65 M less its 1280-wide head and fc)
    assert count_parameters(model.features.backbone) == 2_958_848


def test_model_summary_at_cpu_small_widths():
    from sgdn.model.summary import summarize

    summary = summarize(_small(pretrained="efficientnet-lite0", input_size=224), 64)
    assert summary["parameters"] == 3_655_015  # the same at every input size
    assert summary["feature_shape"] == [1, 80, 16, 16]


def test_train_flag_sets_the_config(tmp_path):
    from sgdn.commands import train

    parser = argparse.ArgumentParser()
    train.add_arguments(parser)
    config = tmp_path / "c.yaml"
    config.write_text("model:\n  backbone: efficientnet_lite0\n")
    args = parser.parse_args(["--config", str(config), "--pretrained", "efficientnet-lite0"])
    assert train.resolve_config(args).model.pretrained == "efficientnet-lite0"


def test_pretrained_names_must_match_the_backbone():
    with pytest.raises(ValueError, match=r"efficientnet_lite0.*not resnet18.*imagenet"):
        build_backbone("resnet18", pretrained="efficientnet-lite0")
    with pytest.raises(ValueError, match=r"not efficientnet_lite0.*efficientnet-lite0"):
        build_backbone("efficientnet_lite0", pretrained="imagenet")
    with pytest.raises(ValueError, match=r"one of \['efficientnet-lite0', 'imagenet'\]"):
        build_backbone("efficientnet_lite0", pretrained="coco")
    with pytest.raises(ValueError, match=r"output stride \[8, 16, 32\], got 4"):
        build_backbone("efficientnet_lite0", 4)


def test_mismatched_files_name_the_first_bad_tensor(tmp_path, file_state):
    def fails(state, match):
        path = tmp_path / "bad.pth"
        torch.save(state, path)
        with pytest.raises(ValueError, match=match):
            build_backbone("efficientnet_lite0", weights_file=path)

    fails({"_conv_stem.weight": torch.zeros(1)}, r"conv_stem\.weight.*shape \[1\] in the file")
    wrong = dict(file_state, **{"_blocks.5._depthwise_conv.weight": torch.zeros(3, 1, 3, 3)})
    fails(wrong, r"blocks\.3\.0\.conv_dw\.weight \(in the file: _blocks\.5\._depthwise_conv")
    fails({k: v for k, v in file_state.items() if "_blocks.7." not in k}, r"no tensor blocks\.3\.2")
    fails(dict(file_state, **{"_blocks.16._bn0.bias": torch.zeros(1)}), r"_blocks\.16\._bn0\.bias")
    extra = dict(lite0.to_timm_names(file_state, "f"), **{"blocks.9.0.bn1.bias": torch.zeros(1)})
    fails(extra, r"1 of its tensors have no place in it, the first blocks\.9\.0\.bn1\.bias")
    (tmp_path / "junk.pth").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a readable PyTorch state dict"):
        build_backbone("efficientnet_lite0", weights_file=tmp_path / "junk.pth")


def test_corrupted_installed_file_says_reinstall(tmp_path, monkeypatch, file_state):
    path = tmp_path / lite0.LITE0_FILE
    torch.save(file_state, path)  # same tensors, other bytes: the sha256 differs
    monkeypatch.setattr(lite0, "lite0_weights_path", lambda: path)
    with pytest.raises(ValueError, match=r"corrupted.*pip install --force-reinstall"):
        build_backbone("efficientnet_lite0", pretrained="efficientnet-lite0")


# Cornell sample objects (image numbers), by kind; each kind has two or more objects.
OBJECTS = {
    "sunglasses": [(106, 107, 108, 109), (133, 134, 135, 136)],
    "shoe": [(110, 111, 112, 113), (114, 115, 116, 117)],
    "stick": [(118, 119, 120, 121), (129, 130, 131, 132)],  # a torch, a marker pen
    "box": [(137, 138, 139, 140), (141, 142, 143, 144), (145, 146, 147, 148), (149, 150, 151)],
}


def _object_crop(cornell: Path, number: int, size: int) -> torch.Tensor:
    """A square crop around the labelled grasps of Cornell image ``number`` (in the samples'
    folder ``cornell``), ImageNet-normalised."""
    folder = cornell / "01"
    lines = read_number_lines(folder / f"pcd{number:04d}cpos.txt", 2, "x y")
    corners = np.array([values for _, values in lines])  # x right, y down, pixels
    (x0, y0), (x1, y1) = corners.min(0), corners.max(0)
    cx, cy, side = (x0 + x1) / 2, (y0 + y1) / 2, max(160.0, 1.6 * max(x1 - x0, y1 - y0))
    box = (cx - side / 2, cy - side / 2, cx + side / 2, cy + side / 2)
    image = Image.open(folder / f"pcd{number:04d}r.png").convert("RGB").crop(box)
    pixels = np.array(image.resize((size, size), Image.BILINEAR))
    mean, std = (torch.tensor(v).view(3, 1, 1) for v in (IMAGENET_MEAN, IMAGENET_STD))
    return (torch.from_numpy(pixels).permute(2, 0, 1).float() / 255 - mean) / std


def test_pretrained_classifier_names_real_objects(cornell_samples):
    from timm.data import ImageNetInfo

    classifier = lite0.build_lite0_classifier()
    names = ImageNetInfo().index_to_description
    with torch.no_grad():
        probabilities = classifier(
            torch.stack([_object_crop(cornell_samples, n, 224) for n in (109, 116)])
        )
    probabilities = probabilities.softmax(1)
    top5 = [[names(i).lower() for i in row.topk(5).indices.tolist()] for row in probabilities]
    assert any("sunglass" in name for name in top5[0]), top5[0]
    assert any(k in name for name in top5[1] for k in ("loafer", "shoe", "sandal")), top5[1]
    assert probabilities.max(1).values.min() > 0.05  # 1000 classes: chance is 0.001


def _leave_one_object_out(features: torch.Tensor, kinds: list[str], objects: list[int]) -> float:
    """Nearest-centroid accuracy (cosine) with each object's images held out in turn."""
    features = torch.nn.functional.normalize(features, dim=1)
    names, correct = sorted(set(kinds)), 0
    for held_out in set(objects):
        train = [i for i, o in enumerate(objects) if o != held_out]
        test = [i for i, o in enumerate(objects) if o == held_out]
        centroids = torch.stack(
            [features[[i for i in train if kinds[i] == name]].mean(0) for name in names]
        )
        guesses = (features[test] @ centroids.T).argmax(1).tolist()
        correct += sum(names[g] == kinds[i] for g, i in zip(guesses, test, strict=True))
    return correct / len(objects)


def test_pretrained_features_separate_object_kinds(pretrained_backbone, cornell_samples):
    crops, kinds, objects = [], [], []
    instances = [(kind, numbers) for kind, group in OBJECTS.items() for numbers in group]
    for object_id, (kind, numbers) in enumerate(instances):
        for number in numbers[:3]:  # three images of each object keep the test quick
            crops.append(_object_crop(cornell_samples, number, 112))
            kinds.append(kind)
            objects.append(object_id)
    images = torch.stack(crops)
    torch.manual_seed(0)
    random_backbone = build_backbone("efficientnet_lite0").eval()
    with torch.no_grad():
        accuracy = {
            name: _leave_one_object_out(net(images)["out"].mean((2, 3)), kinds, objects)
            for name, net in (("pretrained", pretrained_backbone), ("random", random_backbone))
        }
    print(f"leave-one-object-out nearest-centroid accuracy on {len(kinds)} crops: {accuracy}")
    assert accuracy["pretrained"] >= 0.75, accuracy
    assert accuracy["pretrained"] >= accuracy["random"] + 0.3, accuracy
