"""The rectangle metric against hand-computed values."""

import math

import numpy as np
import pytest

from sgdn.data.sample import GraspLabel, GroundTruth
from sgdn.geometry import TriangleGrasp
from sgdn.metric import (
    MetricSettings,
    evaluate_predictions,
    grasp_is_correct,
    rectangle_iou,
    rectangles_from_label,
)


def rect(x, y, angle, opening, jaw):
    return np.array([x, y, angle, opening, jaw], float)


@pytest.mark.parametrize("mode", ["exact", "raster"])
def test_iou_identical_and_disjoint(mode):
    a = rect(50, 50, 0.3, 40, 20)
    assert rectangle_iou(a, a, mode) == pytest.approx(1.0)
    assert rectangle_iou(a, rect(200, 200, 0.3, 40, 20), mode) == 0.0


def test_iou_known_partial_overlap():
    # two 40x20 axis-aligned rectangles shifted by 20 px along x: overlap 20x20 = 400,
    # union 800 + 800 - 400 = 1200 -> 1/3
    a, b = rect(50, 50, 0, 40, 20), rect(70, 50, 0, 40, 20)
    assert rectangle_iou(a, b, "exact") == pytest.approx(1 / 3)
    # raster counts pixels whose centres are inside; for integer-aligned rectangles it is close
    assert rectangle_iou(a, b, "raster") == pytest.approx(1 / 3, abs=0.03)


def test_iou_rotated_square_hand_computed():
    # a square and the same square rotated 45 deg about its centre: the intersection is a regular
    # octagon with area 2*(sqrt(2)-1)*s^2 for side s -> IoU = octagon / (2 s^2 - octagon)
    s = 20.0
    octagon = 2 * (math.sqrt(2) - 1) * s**2
    expected = octagon / (2 * s**2 - octagon)
    assert rectangle_iou(rect(0, 0, 0, s, s), rect(0, 0, math.pi / 4, s, s)) == pytest.approx(
        expected
    )


def test_iou_mode_is_validated():
    with pytest.raises(ValueError, match="iou"):
        rectangle_iou(rect(0, 0, 0, 1, 1), rect(0, 0, 0, 1, 1), "fuzzy")


def gt(*rects, directional=False):
    return GroundTruth(np.stack(rects), directional=directional)


def test_thirty_degree_boundary():
    truth = gt(rect(100, 100, 0, 60, 40))
    assert grasp_is_correct(TriangleGrasp(100, 100, math.radians(29.9), 60), truth)
    assert not grasp_is_correct(TriangleGrasp(100, 100, math.radians(30.1), 60), truth)


def test_symmetric_wrap_around_at_pi_and_half_pi():
    # ground truth at -89 deg, prediction at +89 deg: 2 deg apart modulo pi
    truth = gt(rect(100, 100, math.radians(-89), 60, 40))
    assert grasp_is_correct(TriangleGrasp(100, 100, math.radians(89), 60), truth)
    # a parallel-jaw rectangle at 0 matches a triangle pointing the other way (pi)
    truth0 = gt(rect(100, 100, 0.0, 60, 40))
    assert grasp_is_correct(TriangleGrasp(100, 100, math.pi, 60), truth0)


def test_directional_wrap_around_at_two_pi():
    truth = gt(rect(100, 100, math.radians(355), 60, 40), directional=True)
    assert grasp_is_correct(TriangleGrasp(100, 100, math.radians(5), 60), truth)
    # the opposite direction is a different three-finger grasp
    assert not grasp_is_correct(TriangleGrasp(100, 100, math.radians(175), 60), truth)
    # unless the user asks for the symmetric comparison
    sym = MetricSettings(angle_mode="symmetric")
    assert grasp_is_correct(TriangleGrasp(100, 100, math.radians(175), 60), truth, sym)


def test_iou_threshold_and_jaw_mode():
    truth = gt(rect(100, 100, 0, 60, 40))
    # shifted 36 px along the opening: overlap 24x40 / union (2*2400 - 960) = 0.25 -> not above
    assert not grasp_is_correct(TriangleGrasp(136, 100, 0, 60), truth)
    assert grasp_is_correct(TriangleGrasp(130, 100, 0, 60), truth)
    # with jaw = opening / 2 = 30 the predicted rectangle is 60x30 inside 60x40: IoU 0.75
    half = MetricSettings(jaw="half-opening")
    assert grasp_is_correct(TriangleGrasp(100, 100, 0, 60), truth, half)


def test_evaluate_top1_topk_and_missing():
    truth = {
        "a": gt(rect(100, 100, 0, 60, 40)),
        "b": gt(rect(100, 100, 0, 60, 40)),
        "c": gt(rect(100, 100, 0, 60, 40)),
    }
    good = TriangleGrasp(100, 100, 0, 60, score=0.5)
    bad = TriangleGrasp(300, 300, 0, 60, score=0.9)
    predictions = {"a": [good], "b": [bad, good], "zzz": [good]}  # c has no prediction
    top1 = evaluate_predictions(predictions, truth)
    assert top1["per_image"] == {"a": True, "b": False, "c": False}
    assert top1["accuracy"] == pytest.approx(1 / 3)
    assert (top1["num_images"], top1["num_correct"]) == (3, 1)
    assert top1["num_missing_predictions"] == 1
    assert top1["num_unknown_predictions"] == 1
    assert top1["settings"]["angle_mode"] == "symmetric"
    top2 = evaluate_predictions(predictions, truth, MetricSettings(top_k=2))
    assert top2["per_image"]["b"] is True


def test_region_label_scoring_is_directional_on_the_circle():
    label = GraspLabel.empty(50, 50)
    label.confidence[20:23, 20:23] = 1
    label.angles[0, 20:23, 20:23] = math.radians(350)
    label.width[20:23, 20:23] = 30
    truth = GroundTruth(np.zeros((0, 5)), directional=True, label=label)
    assert grasp_is_correct(TriangleGrasp(21, 21, math.radians(10), 30), truth)
    assert not grasp_is_correct(TriangleGrasp(21, 21, math.radians(170), 30), truth)
    assert not grasp_is_correct(
        TriangleGrasp(40, 40, math.radians(350), 30), truth
    )  # off the region
    # an unconstrained (round-object) pixel accepts any direction
    label.any_angle[21, 21] = True
    assert grasp_is_correct(TriangleGrasp(21, 21, math.radians(170), 30), truth)
    rects = rectangles_from_label(label, (21, 21), 0.5, 1.0, 40)
    assert rects.shape == (2, 5)  # the any-angle rectangle and the labelled direction
