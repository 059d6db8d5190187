"""Test-time averaging over turned and mirrored copies: maps back, equivariance, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from tests.test_detect_detector import make_detector

from sgdn.config import ModelConfig
from sgdn.detect.detector import GraspDetector
from sgdn.detect.tta import (
    TTA_MODES,
    angle_classes_back,
    averaged_network,
    outputs_back,
    transform_input,
    tta_copies,
)
from sgdn.encoding import angle_to_bin, bin_to_angle
from sgdn.model import GraspOutputs, build_model

K = 36


class SpotDirectionModel(torch.nn.Module):
    """An exactly equivariant stand-in: grasp probability follows brightness; every pixel's
    angle is the direction from the input's centre to its brightest pixel (one-hot class,
    counter-clockwise on screen); width 30 px."""

    def forward(self, images):
        b, _, h, w = images.shape
        brightness = images.mean(dim=1)
        confidence = torch.stack([torch.zeros_like(brightness), 20 * (brightness - 0.5)], dim=1)
        angle = torch.full((b, K, h, w), -5.0)
        for i, flat in enumerate(brightness.flatten(1).argmax(1).tolist()):
            row, col = divmod(flat, w)
            theta = math.atan2(-(row - (h - 1) / 2), col - (w - 1) / 2)
            angle[i, angle_to_bin(theta, K)] = 5.0
        return GraspOutputs(confidence, angle, torch.full((b, 1, h, w), 30 / 150))


def spot_image(size=64, x=50, y=20):
    rows, cols = np.mgrid[0:size, 0:size]
    spot = 200 * np.exp(-((cols - x) ** 2 + (rows - y) ** 2) / 18.0)  # one brightest pixel
    return np.repeat((40 + spot).astype(np.uint8)[:, :, None], 3, axis=2)


def test_copies_of_each_mode():
    assert tta_copies("none") == [(0, False)]
    assert tta_copies("hflip") == [(0, False), (0, True)]
    assert tta_copies("rot4") == [(0, False), (1, False), (2, False), (3, False)]
    assert len(tta_copies("d4")) == 8 and len(set(tta_copies("d4"))) == 8
    with pytest.raises(ValueError, match="one of"):
        tta_copies("rot8")


def test_one_pixel_maps_back_by_hand():
    # a grasp at row 0, column 1 of a 4 x 4 input, direction class 2 (20 deg); turned a quarter
    # counter-clockwise (numpy.rot90) it sits at row 2, column 0 with class 2 + 9 = 11
    turned = torch.zeros(1, K, 4, 4)
    turned[0, 11, 2, 0] = 1.0
    copy = GraspOutputs(turned[:, :2], turned, turned[:, :1])
    back = outputs_back(copy, (1, False)).angle
    assert back[0, 2, 0, 1] == 1.0 and back.sum() == 1.0
    # mirrored (columns reversed): row 0, column 2, class 18 - 2 = 16 (160 deg = 180 - 20)
    mirrored = torch.zeros(1, K, 4, 4)
    mirrored[0, 16, 0, 2] = 1.0
    back = outputs_back(GraspOutputs(mirrored[:, :2], mirrored, mirrored[:, :1]), (0, True))
    assert back.angle[0, 2, 0, 1] == 1.0 and back.angle.sum() == 1.0
    assert back.width[0, 0, 0, 1] == 0.0  # width channel 0 was class 0: moved, not classed


def test_angle_classes_back_match_the_geometry():
    for copy in tta_copies("d4"):
        turns, mirrored = copy
        for i in range(K):
            theta = bin_to_angle(i, K)
            moved = (math.pi - theta if mirrored else theta) + turns * math.pi / 2
            assert angle_classes_back(K, copy)[i] == angle_to_bin(moved, K)


def test_input_copies_turn_like_numpy():
    image = torch.arange(12.0).reshape(1, 1, 3, 4)
    for turns, mirrored in tta_copies("d4"):
        expected = image.numpy()[0, 0]
        expected = np.rot90(expected[:, ::-1] if mirrored else expected, turns)
        assert np.array_equal(transform_input(image, (turns, mirrored))[0, 0], expected)


@pytest.mark.parametrize("mode", TTA_MODES)
def test_an_equivariant_model_is_unchanged_by_averaging(mode):
    detector = make_detector(SpotDirectionModel(), tta=mode)
    plain = make_detector(SpotDirectionModel())
    batch, _ = plain.preprocess([spot_image()])
    averaged, single = detector.network(batch), plain.network(batch)
    for a, s in zip(averaged, single, strict=True):
        assert torch.allclose(a, s, atol=1e-5)  # every copy agreed, once mapped back
    best = detector.detect(spot_image()).best
    assert best.theta == pytest.approx(bin_to_angle(angle_to_bin(math.atan2(11.5, 18.5), K), K))


def test_averaged_network_is_equivariant():
    # a random network is not; its d4 average is, exactly: a quarter turn of the input turns
    # the maps and moves every angle class by k/4
    torch.manual_seed(0)
    cfg = ModelConfig(backbone="resnet18", num_angle_bins=K, input_size=32)
    model = build_model(cfg).eval()
    network = averaged_network(model, "d4")
    x = torch.rand(2, 3, 32, 32)
    with torch.no_grad():
        plain, turned = network(x), network(torch.rot90(x, 1, dims=(-2, -1)))
    expected_angle = torch.rot90(plain.angle, 1, dims=(-2, -1)).roll(K // 4, dims=1)
    assert torch.allclose(turned.angle, expected_angle, atol=1e-4)
    assert torch.allclose(turned.confidence, torch.rot90(plain.confidence, 1, (-2, -1)), atol=1e-4)
    raw, raw_turned = model(x), model(torch.rot90(x, 1, dims=(-2, -1)))
    assert not torch.allclose(raw_turned.angle, torch.rot90(raw.angle, 1, (-2, -1)).roll(9, 1))


def test_modes_need_angle_classes_that_map():
    cfg = ModelConfig(backbone="resnet18", num_angle_bins=30, input_size=32)
    with pytest.raises(ValueError, match="multiple of 4"):
        GraspDetector.from_config(_experiment(cfg), tta="rot4")
    GraspDetector.from_config(_experiment(cfg), tta="hflip")  # 30 is even
    with pytest.raises(ValueError, match="one of"):
        make_detector(SpotDirectionModel(), tta="flip")
    with pytest.raises(ValueError, match="square input, got 32x64"):
        averaged_network(SpotDirectionModel(), "d4")(torch.rand(1, 3, 32, 64))
    assert (
        averaged_network(SpotDirectionModel(), "hflip")(torch.rand(1, 3, 32, 64)).width.shape[-1]
        == 64
    )


def test_parser_choices_agree_with_the_modes():
    import argparse

    from sgdn.commands._options import add_detect_arguments

    parser = argparse.ArgumentParser()
    add_detect_arguments(parser)
    (action,) = [a for a in parser._actions if a.dest == "tta"]
    assert tuple(action.choices) == TTA_MODES and action.default is None  # the model's


def _experiment(model_cfg):
    from dataclasses import replace

    from sgdn.config import ExperimentConfig

    return replace(ExperimentConfig(), model=model_cfg)


def test_batches_average_as_their_images_alone():
    # copies pass the network together or apart (PASS_IMAGES): the same maps either way
    torch.manual_seed(0)
    model = build_model(ModelConfig(backbone="resnet18", num_angle_bins=K, input_size=32)).eval()
    network = averaged_network(model, "rot4")
    x = torch.rand(9, 3, 32, 32)
    with torch.no_grad():
        together = network(x)
        alone = [network(x[i : i + 1]) for i in range(len(x))]
    for field, parts in zip(together, zip(*alone, strict=True), strict=True):
        assert torch.allclose(field, torch.cat(parts), atol=1e-4)
