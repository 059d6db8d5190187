"""SGDN loss terms against hand-computed values."""

from __future__ import annotations

import math

import pytest
import torch

from sgdn.config import LossConfig
from sgdn.model import GraspOutputs
from sgdn.model.losses import SGDNLoss, check_finite

K = 8
H = W = 4


def _targets(grasp_pixels=((0, 0), (1, 2)), angle=0.0, width_px=150.0):
    confidence = torch.zeros(1, H, W, dtype=torch.uint8)
    angles = torch.full((1, 4, H, W), float("nan"), dtype=torch.float16)
    width = torch.zeros(1, H, W, dtype=torch.float16)
    for row, col in grasp_pixels:
        confidence[0, row, col] = 1
        angles[0, 0, row, col] = angle
        width[0, row, col] = width_px
    any_angle = torch.zeros(1, H, W, dtype=torch.bool)
    return {"confidence": confidence, "angles": angles, "any_angle": any_angle, "width": width}


def _outputs(fill=0.0, requires_grad=False):
    def make(c):
        return torch.full((1, c, H, W), fill, requires_grad=requires_grad)

    return GraspOutputs(make(2), make(K), make(1))


def test_zero_logits_give_log2_and_width_mse():
    terms = SGDNLoss(LossConfig(), K)(_outputs(), _targets(width_px=75.0))
    assert terms["confidence"].item() == pytest.approx(math.log(2), rel=1e-6)
    assert terms["angle"].item() == pytest.approx(math.log(2), rel=1e-6)
    assert terms["width"].item() == pytest.approx(0.5**2, rel=1e-6)  # 75 px -> 0.5
    assert terms["total"].item() == pytest.approx(2 * math.log(2) + 0.25, rel=1e-6)


def test_weights_and_positive_weight():
    cfg = LossConfig(confidence_weight=2.0, angle_weight=0.5, width_weight=3.0)
    terms = SGDNLoss(cfg, K)(_outputs(), _targets(width_px=150.0))
    assert terms["total"].item() == pytest.approx(2.5 * math.log(2) + 3.0, rel=1e-6)
    # graspable pixel logits favour class 1: a heavier positive class changes the mean
    outputs = _outputs()
    outputs.confidence[:, 1] = 2.0
    plain = SGDNLoss(LossConfig(), K)(outputs, _targets())["confidence"]
    weighted = SGDNLoss(LossConfig(positive_weight=5.0), K)(outputs, _targets())["confidence"]
    assert weighted.item() != pytest.approx(plain.item())


def test_confidence_loss_is_the_class_weighted_mean():
    """Logits (0, 2) everywhere, positive weight 4: as ``F.cross_entropy``'s own weighted mean."""
    outputs = _outputs()
    outputs.confidence[:, 1] = 2.0
    plain = SGDNLoss(LossConfig(positive_weight=4.0), K)(outputs, _targets())
    weighted = torch.nn.functional.cross_entropy(
        outputs.confidence, _targets()["confidence"].long(), weight=torch.tensor([1.0, 4.0])
    )
    assert plain["confidence"].item() == pytest.approx(weighted.item(), rel=1e-6)


def test_correct_angle_class_gives_small_angle_loss():
    angle = 2 * math.pi * 3 / K  # class 3
    outputs = _outputs(fill=-12.0)
    outputs.angle[:, 3] = 12.0
    terms = SGDNLoss(LossConfig(), K)(outputs, _targets(angle=angle))
    assert terms["angle"].item() < 1e-4
    outputs.angle[:, 3] = -12.0
    outputs.angle[:, 4] = 12.0  # wrong class: two classes off by 12
    wrong = SGDNLoss(LossConfig(), K)(outputs, _targets(angle=angle))
    assert wrong["angle"].item() == pytest.approx(2 * 12.0 / K, rel=1e-3)


def test_any_angle_pixels_want_every_class():
    targets = _targets()
    targets["any_angle"][0, 0, 0] = True
    targets["angles"][0, 0, 0, 0] = float("nan")
    outputs = _outputs(fill=-12.0)
    outputs.angle[0, :, 0, 0] = 12.0  # all classes on at the any-angle pixel
    outputs.angle[0, 0, 1, 2] = 12.0  # class 0 at the other pixel
    assert SGDNLoss(LossConfig(), K)(outputs, targets)["angle"].item() < 1e-4


def test_pixels_covered_by_angle_and_width_terms():
    targets = _targets(width_px=150.0)
    grasp_only = SGDNLoss(LossConfig(), K)(_outputs(), targets)
    everywhere = SGDNLoss(LossConfig(angle_pixels="all", width_pixels="all"), K)(
        _outputs(), targets
    )
    assert grasp_only["width"].item() == pytest.approx(1.0)
    assert everywhere["width"].item() == pytest.approx(2 / (H * W))  # 2 grasp pixels of 16
    assert everywhere["angle"].item() == pytest.approx(math.log(2), rel=1e-6)


def test_no_grasp_pixels_keeps_finite_terms_and_gradients():
    outputs = _outputs(requires_grad=True)
    terms = SGDNLoss(LossConfig(), K)(outputs, _targets(grasp_pixels=()))
    assert terms["angle"].item() == 0.0 and terms["width"].item() == 0.0
    terms["total"].backward()
    assert outputs.confidence.grad is not None and outputs.angle.grad is not None


def test_non_finite_term_is_named():
    terms = {"confidence": torch.tensor(0.1), "angle": torch.tensor(float("nan"))}
    with pytest.raises(FloatingPointError, match="non-finite angle loss"):
        check_finite(terms)
    check_finite({"confidence": torch.tensor(1.0), "total": torch.tensor(1.0)})


def test_direction_term_asks_which_of_two_opposite_classes_a_one_way_grasp_is():
    # K = 8: class 0 (theta 0) is opposite class 4 (pi). Pixel (0, 0): one-way at 0 with logits
    # 2 vs 0; pixel (1, 2): one-way at pi with equal logits; pixel (2, 2): two-way (0 and pi),
    # not counted; pixel (3, 3): no grasp, not counted whatever its logits.
    targets = _targets(grasp_pixels=((0, 0), (1, 2), (2, 2)))
    targets["angles"][0, 0, 1, 2] = math.pi
    targets["angles"][0, 1, 2, 2] = math.pi
    outputs = _outputs()
    outputs.angle[0, 0, 0, 0] = 2.0
    outputs.angle[0, 0, 1, 2] = outputs.angle[0, 4, 1, 2] = 1.0
    outputs.angle[0, 0, 2, 2] = 9.0  # two-way pixel: no direction to prefer, not counted
    outputs.angle[0, 0, 3, 3] = 9.0
    want = (math.log1p(math.exp(-2.0)) + math.log(2)) / 2
    terms = SGDNLoss(LossConfig(), K)(outputs, targets)
    assert terms["direction"].item() == pytest.approx(want, rel=1e-6)
    weighted = SGDNLoss(LossConfig(direction_weight=2.0), K)(outputs, targets)
    assert weighted["total"].item() == pytest.approx(terms["total"].item() + 2 * want, rel=1e-6)
    # only two-way grasps: nothing to tell apart, 0 with a gradient
    outputs = _outputs(requires_grad=True)
    two_way = _targets(grasp_pixels=((2, 2),))
    two_way["angles"][0, 1, 2, 2] = math.pi
    terms = SGDNLoss(LossConfig(direction_weight=1.0), K)(outputs, two_way)
    assert terms["direction"].item() == 0.0
    terms["total"].backward()
    with pytest.raises(ValueError, match="k must be even"):
        SGDNLoss(LossConfig(direction_weight=1.0), 9)
