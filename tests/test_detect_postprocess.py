"""Decoding the network's maps into triangle grasps, on hand-built output tensors."""

from __future__ import annotations

import math
from typing import NamedTuple

import pytest
import torch

from sgdn.decoding import best_grasps, decode_best, peak_decodings, peak_grasps
from sgdn.encoding import angle_to_bin, encode_width

try:
    from sgdn.model import GraspOutputs
except ImportError:  # the model package may not exist yet in a partial checkout

    class GraspOutputs(NamedTuple):
        confidence: torch.Tensor
        angle: torch.Tensor
        width: torch.Tensor


K = 36


def blank(batch=1, height=32, width=40, k=K):
    confidence = torch.zeros(batch, 2, height, width)
    confidence[:, 0] = 4.0  # background everywhere: p(grasp) = sigmoid(-4) ~ 0.018
    angle = torch.full((batch, k, height, width), -6.0)
    widths = torch.zeros(batch, 1, height, width)
    return GraspOutputs(confidence, angle, widths)


def put(outputs, b, row, col, prob, theta, width_px, extra_angles=()):
    logit = math.log(prob / (1 - prob))
    outputs.confidence[b, 0, row, col] = 0.0
    outputs.confidence[b, 1, row, col] = logit
    outputs.angle[b, angle_to_bin(theta, K), row, col] = 3.0
    for a in extra_angles:
        outputs.angle[b, angle_to_bin(a, K), row, col] = 1.0
    outputs.width[b, 0, row, col] = encode_width(width_px)


def test_best_grasp_is_most_confident_pixel_with_its_angle_and_width():
    out = blank(batch=2)
    put(out, 0, 10, 25, 0.9, theta=math.radians(100), width_px=60.0)
    put(out, 0, 20, 5, 0.7, theta=math.radians(10), width_px=30.0)
    put(out, 1, 3, 4, 0.55, theta=math.radians(350), width_px=45.0)
    g0, g1 = best_grasps(out, confidence_threshold=0.5)
    assert (g0.x, g0.y) == (25.0, 10.0)  # x = column, y = row
    assert g0.theta == pytest.approx(math.radians(100))
    assert g0.width == pytest.approx(60.0, abs=1e-3)
    assert g0.score == pytest.approx(0.9, abs=1e-5)
    assert g0.base == 40.0
    assert (g1.x, g1.y) == (4.0, 3.0)
    assert g1.theta == pytest.approx(math.radians(350))


def test_no_candidate_gives_none():
    out = blank(batch=2)
    put(out, 1, 5, 5, 0.6, theta=0.0, width_px=20.0)
    result = best_grasps(out, confidence_threshold=0.5)
    assert result[0] is None and result[1] is not None
    assert best_grasps(out, confidence_threshold=0.7) == [None, None]


def test_every_angle_above_half_is_reported_most_probable_first():
    out = blank()
    put(out, 0, 8, 8, 0.95, theta=math.radians(40), width_px=50, extra_angles=[math.radians(220)])
    (decoding,) = decode_best(out)
    assert decoding.grasp.theta == pytest.approx(math.radians(40))
    assert [math.degrees(a) for a in decoding.angles] == pytest.approx([40.0, 220.0])
    assert decoding.angle_scores[0] > decoding.angle_scores[1] > 0.5
    assert [g.theta for g in decoding.alternatives()] == pytest.approx(list(decoding.angles))


def test_every_class_is_ranked_with_its_probability_the_likely_ones_first():
    out = blank()
    put(out, 0, 8, 8, 0.95, theta=math.radians(40), width_px=50, extra_angles=[math.radians(220)])
    out.angle[0, angle_to_bin(math.radians(130), K), 8, 8] = -1.0  # p = 0.27: unlikely, possible
    (decoding,) = decode_best(out)
    ranked = [round(math.degrees(a)) for a in decoding.ranked_angles]
    assert len(ranked) == K and sorted(ranked) == list(range(0, 360, 10))
    assert ranked[:3] == [40, 220, 130]  # by probability: sigmoid(3), sigmoid(1), sigmoid(-1)
    assert decoding.ranked_scores[:3] == pytest.approx([0.9526, 0.7311, 0.2689], abs=1e-4)
    assert decoding.ranked_scores[3] == pytest.approx(1 / (1 + math.exp(6)), rel=1e-4)
    assert list(decoding.ranked_scores) == sorted(decoding.ranked_scores, reverse=True)
    assert len(decoding.angles) == 2  # the likely directions stay the ones above 0.5


def test_peaks_respect_min_distance_and_order():
    out = blank(height=48, width=48)
    put(out, 0, 10, 10, 0.9, theta=0.0, width_px=40)
    put(out, 0, 10, 13, 0.8, theta=1.0, width_px=40)  # within 5 px of the stronger one
    put(out, 0, 30, 30, 0.85, theta=2.0, width_px=70)
    put(out, 0, 40, 5, 0.45, theta=3.0, width_px=70)  # below threshold
    (grasps,) = peak_grasps(out, top_k=10, min_distance=5)
    assert [(g.x, g.y) for g in grasps] == [(10.0, 10.0), (30.0, 30.0)]
    assert grasps[1].width == pytest.approx(70.0, abs=1e-3)
    (close,) = peak_grasps(out, top_k=10, min_distance=1)
    assert len(close) == 3
    (one,) = peak_grasps(out, top_k=1, min_distance=1)
    assert [(g.x, g.y) for g in one] == [(10.0, 10.0)]


def test_peaks_empty_image_and_bad_arguments():
    out = blank(batch=2)
    assert peak_decodings(out, top_k=5) == [[], []]
    with pytest.raises(ValueError, match="top_k"):
        peak_grasps(out, top_k=0)
    with pytest.raises(TypeError, match="GraspOutputs"):
        best_grasps(torch.zeros(1, 2, 4, 4))
    with pytest.raises(ValueError, match=r"\[B, 2, H, W\]"):
        best_grasps(
            GraspOutputs(torch.zeros(1, 3, 4, 4), torch.zeros(1, K, 4, 4), torch.zeros(1, 1, 4, 4))
        )


def test_negative_width_output_is_clamped():
    out = blank()
    put(out, 0, 2, 2, 0.9, theta=0.0, width_px=10)
    out.width[0, 0, 2, 2] = -0.5
    (grasp,) = best_grasps(out)
    assert grasp.width == 0.0


def test_smoothing_keeps_constant_maps_and_mass_and_zero_is_the_raw_map():
    from sgdn.decoding import grasp_probability, smoothed_probability

    logits = torch.randn(2, 2, 12, 15)
    assert torch.equal(smoothed_probability(logits, 0.0), grasp_probability(logits))
    flat = torch.zeros(1, 2, 9, 9)  # p = 0.5 everywhere
    assert torch.allclose(smoothed_probability(flat, 1.5), torch.full((1, 9, 9), 0.5))
    spike = blank(height=31, width=31).confidence
    spike[0, 0, 15, 15], spike[0, 1, 15, 15] = 0.0, 20.0  # p = 1 at the centre only
    raw, smooth = grasp_probability(spike), smoothed_probability(spike, 2.0)
    assert smooth.sum().item() == pytest.approx(raw.sum().item(), rel=1e-5)  # kernel sums to 1
    # the centre keeps the Gaussian's own weight: (1 / sum_t exp(-t^2 / 8), t = -6..6)^2
    weight = 1 / sum(math.exp(-(t**2) / 8) for t in range(-6, 7))
    background = raw[0, 0, 0].item()
    assert smooth[0, 15, 15].item() == pytest.approx(weight**2 + background * (1 - weight**2))
    with pytest.raises(ValueError, match="sigma must be >= 0"):
        smoothed_probability(logits, -1.0)


def test_smoothing_picks_a_confident_neighbourhood_over_one_stray_pixel():
    from sgdn.decoding import GraspDecoder

    out = blank(height=32, width=40)
    put(out, 0, 5, 5, 0.95, theta=0.0, width_px=10.0)  # one stray pixel, the raw maximum
    for row in range(18, 25):  # a 7 x 7 block of confident pixels centred on (21, 30)
        for col in range(27, 34):
            put(out, 0, row, col, 0.8, theta=math.radians(90), width_px=50.0)
    raw = decode_best(out, 0.5)[0].grasp
    assert (raw.x, raw.y) == (5.0, 5.0)
    smooth = decode_best(out, 0.5, sigma=2.0)[0].grasp
    assert (smooth.x, smooth.y) == (30.0, 21.0) and smooth.width == pytest.approx(50.0, abs=1e-3)
    assert smooth.score < 0.8  # the smoothed map's value there
    peaks = peak_decodings(out, top_k=2, min_distance=3, threshold=0.3, sigma=2.0)[0]
    assert [(d.col, d.row) for d in peaks] == [(30, 21)]  # the stray pixel falls under 0.3
    decoder = GraspDecoder(confidence_threshold=0.5, sigma=2.0)
    assert decoder.decode(out)[0][0].grasp == smooth
    with pytest.raises(ValueError, match="sigma must be >= 0"):
        GraspDecoder(sigma=-0.5)


def test_decoder_and_detector_take_sigma_from_the_config():
    from sgdn.config import load_config
    from sgdn.decoding import GraspDecoder
    from sgdn.detect.detector import GraspDetector

    cfg = load_config(None, ["detect.sigma=1.5", "model.backbone=resnet18"])
    assert GraspDecoder.from_config(cfg).sigma == 1.5
    assert GraspDecoder.from_config(load_config(None)).sigma == 0.0  # the paper: the raw map
    detector = GraspDetector.from_config(cfg, sigma=0.5)
    assert detector.decoder.sigma == 0.5
    with pytest.raises(ValueError, match="detect.sigma must be >= 0"):
        load_config(None, ["detect.sigma=-1"])
    # a config of an earlier release (train.confidence_sigma) still says the same
    assert load_config(None, ["train.confidence_sigma=1.5"]).detect.sigma == 1.5


def test_min_opening_floors_widths_in_network_input_pixels():
    import numpy as np

    from sgdn.decoding import GraspDecoder

    out = blank(height=32, width=40)
    put(out, 0, 10, 12, 0.9, theta=0.0, width_px=6.0)  # a thin object's opening: 6 input px
    halve = np.array([[0.5, 0.0, 0.0], [0.0, 0.5, 0.0]])  # original -> input: half size
    plain = GraspDecoder(confidence_threshold=0.5).grasps(out, [halve])[0][0]
    assert plain.width == pytest.approx(12.0, abs=1e-3)  # 6 input px = 12 original px
    assert (plain.x, plain.y) == pytest.approx((24.0, 20.0))
    floored = GraspDecoder(confidence_threshold=0.5, min_opening_px=10.0).grasps(out, [halve])
    grasp = floored[0][0]
    assert grasp.width == pytest.approx(20.0)  # 10 input px = 20 original px
    assert (grasp.x, grasp.y, grasp.theta) == (plain.x, plain.y, plain.theta)
    low = GraspDecoder(confidence_threshold=0.5, min_opening_px=5.0).grasps(out, [halve])
    assert low[0][0].width == pytest.approx(12.0, abs=1e-3)  # wider than the floor: unchanged
    with pytest.raises(ValueError, match="minimum opening must be >= 0"):
        GraspDecoder(min_opening_px=-1.0)


def test_min_opening_comes_from_the_config():
    from sgdn.config import load_config
    from sgdn.decoding import GraspDecoder
    from sgdn.detect.detector import GraspDetector

    cfg = load_config(None, ["detect.min_opening_px=20", "model.backbone=resnet18"])
    assert GraspDecoder.from_config(cfg).min_opening_px == 20.0
    assert GraspDecoder.from_config(load_config(None)).min_opening_px == 0.0  # the paper
    assert GraspDetector.from_config(cfg, min_opening_px=5.0).decoder.min_opening_px == 5.0
    with pytest.raises(ValueError, match="detect.min_opening_px must be >= 0"):
        load_config(None, ["detect.min_opening_px=-3"])


def test_point_score_ranks_a_sure_direction_over_an_unsure_one():
    from sgdn.decoding import GraspDecoder, point_score_map

    out = blank(height=32, width=40)
    put(out, 0, 5, 6, 0.9, theta=0.0, width_px=30.0)
    out.angle[0, angle_to_bin(0.0, K), 5, 6] = 0.0  # its best direction: sigmoid(0) = 0.5
    put(out, 0, 20, 30, 0.8, theta=math.radians(90), width_px=50.0)  # sigmoid(3) ~ 0.953
    plain = decode_best(out, 0.5)[0]
    assert (plain.col, plain.row) == (6, 5) and plain.grasp.score == pytest.approx(0.9, abs=1e-5)
    sure = decode_best(out, 0.5, point_score="grasp-x-direction")[0]
    assert (sure.col, sure.row) == (30, 20)
    assert sure.grasp.score == pytest.approx(0.8 / (1 + math.exp(-3.0)), abs=1e-5)
    assert sure.grasp.theta == pytest.approx(math.radians(90))
    scores = point_score_map(out, point_score="grasp-x-direction")
    assert scores[0, 5, 6].item() == pytest.approx(0.45, abs=1e-5)  # 0.9 x 0.5
    # the threshold applies to the product: 0.45 and 0.76 both fall under 0.8
    assert decode_best(out, 0.8, point_score="grasp-x-direction") == [None]
    peaks = peak_decodings(out, top_k=2, threshold=0.3, point_score="grasp-x-direction")[0]
    assert [(d.col, d.row) for d in peaks] == [(30, 20), (6, 5)]
    decoder = GraspDecoder(confidence_threshold=0.5, point_score="grasp-x-direction")
    assert decoder.decode(out)[0][0].grasp == sure.grasp
    assert decoder.decode(out, top_k=2)[0][0].grasp == sure.grasp
    with pytest.raises(ValueError, match="point score must be one of"):
        GraspDecoder(point_score="direction")
    with pytest.raises(ValueError, match="point score must be one of"):
        point_score_map(out, point_score="direction")


def test_point_score_comes_from_the_config_and_the_parser_agrees():
    import argparse

    from sgdn.commands._options import add_detect_arguments
    from sgdn.config import load_config
    from sgdn.decoding import POINT_SCORES, GraspDecoder
    from sgdn.detect.detector import GraspDetector

    assert GraspDecoder.from_config(load_config(None)).point_score == "grasp"  # the paper's
    cfg = load_config(None, ["detect.point_score=grasp-x-direction", "model.backbone=resnet18"])
    assert GraspDecoder.from_config(cfg).point_score == "grasp-x-direction"
    assert GraspDetector.from_config(cfg, point_score="grasp").decoder.point_score == "grasp"
    with pytest.raises(ValueError, match="detect.point_score must be"):
        load_config(None, ["detect.point_score=best"])
    parser = argparse.ArgumentParser()
    add_detect_arguments(parser)
    (action,) = [a for a in parser._actions if a.dest == "point_score"]
    assert tuple(action.choices) == POINT_SCORES and action.default is None
