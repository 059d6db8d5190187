"""Transforms move image and labels together: same object pixel, same physical direction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sgdn.config import AugmentConfig
from sgdn.data.affine import (
    compose_affine,
    invert_affine,
    map_grasp,
    map_rectangles,
    similarity_affine,
)
from sgdn.data.crops import eval_affine, object_center
from sgdn.data.sample import GraspLabel, Sample
from sgdn.data.transforms import build_eval_transform, build_train_transform
from sgdn.data.warp import warp_image
from sgdn.geometry import TriangleGrasp

THETA = math.radians(30)
REACH = 25.0


def _scene() -> Sample:
    """A white object at (60, 50) and a red marker 25 px away along THETA from it."""
    image = np.zeros((100, 120, 3), np.uint8)
    image[38:63, 45:76] = 255  # the object (white)
    mx, my = 60 + REACH * math.cos(THETA), 50 - REACH * math.sin(THETA)
    rows, cols = np.mgrid[0:100, 0:120]
    image[(cols - mx) ** 2 + (rows - my) ** 2 <= 16] = (255, 0, 0)  # the marker (red)
    label = GraspLabel.empty(100, 120)
    near = (cols - 60) ** 2 + (rows - 50) ** 2 <= 9
    label.confidence[near] = 1
    label.angles[0][near] = THETA
    label.width[near] = 30.0
    rect = np.array([[60.0, 50.0, THETA, 30.0, 40.0]])
    return Sample("s", image, rect, label=label, directional=True)


def _check_together(out: Sample, zoom: float) -> None:
    label = out.label
    rows, cols = np.nonzero(label.confidence)
    assert len(rows) > 10
    assert np.all(out.image[rows, cols].min(axis=1) > 200), "label pixel left its object"
    size = out.image.shape[0]
    hits = 0
    for row, col in zip(rows, cols, strict=True):
        theta = float(label.angles[0, row, col])
        x = col + REACH * zoom * math.cos(theta)
        y = row - REACH * zoom * math.sin(theta)
        r, c = int(round(y)), int(round(x))
        if 0 <= r < size and 0 <= c < size:
            red, green = out.image[r, c, 0], out.image[r, c, 1]
            hits += int(red > 150 and green < 100)
    assert hits >= 0.9 * len(rows), "label angle no longer points at the marker"
    np.testing.assert_allclose(label.width[rows, cols], 30.0 * zoom, rtol=1e-5)
    # the rectangle follows the same way
    rect = out.rectangles[0]
    assert np.all(out.image[int(round(rect[1])), int(round(rect[0]))] > 200)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("hflip", [False, True])
def test_train_transform_moves_image_and_label_together(seed, hflip):
    cfg = AugmentConfig(crop_size=96, zoom_range=(0.8, 1.2), hflip=hflip)
    transform = build_train_transform(cfg)
    sample = _scene()
    rng = np.random.default_rng(seed)
    out = transform(sample, rng)
    zoom = math.sqrt(abs(np.linalg.det(out.affine[:, :2])))
    _check_together(out, zoom)
    assert out.image.shape == (96, 96, 3) and out.label.shape == (96, 96)


def test_rotation_convention_matches_cv2():
    import cv2

    cv2_matrix = cv2.getRotationMatrix2D((10.0, 20.0), 90.0, 1.0)
    mine = similarity_affine((10.0, 20.0), (10.0, 20.0), math.pi / 2)
    np.testing.assert_allclose(mine, cv2_matrix, atol=1e-12)
    grasp = map_grasp(TriangleGrasp(10, 20, 0.2, 30), mine)
    assert grasp.theta == pytest.approx(0.2 + math.pi / 2)
    flipped = map_grasp(
        TriangleGrasp(10, 20, 0.2, 30), similarity_affine((0, 0), (0, 0), 0, 1, True)
    )
    assert flipped.theta == pytest.approx(math.pi - 0.2)


def test_map_grasp_round_trip_and_rectangles():
    affine = similarity_affine((50, 40), (16, 16), 1.1, 0.5, hflip=True)
    grasp = TriangleGrasp(33.0, 44.0, 5.5, 60.0, score=0.7)
    there = map_grasp(grasp, affine)
    assert there.width == pytest.approx(30.0) and there.base == pytest.approx(20.0)
    back = map_grasp(there, invert_affine(affine))
    assert (back.x, back.y, back.width, back.base) == pytest.approx((33.0, 44.0, 60.0, 40.0))
    assert back.theta == pytest.approx(5.5) and back.score == 0.7
    ident = compose_affine(invert_affine(affine), affine)
    np.testing.assert_allclose(ident, [[1, 0, 0], [0, 1, 0]], atol=1e-12)
    rect = map_rectangles(np.array([[33.0, 44.0, 1.4, 60.0, 20.0]]), affine, directional=False)
    assert -math.pi / 2 <= rect[0, 2] < math.pi / 2 and rect[0, 3] == pytest.approx(30.0)


def test_eval_crops():
    sample = _scene()
    image = sample.image
    same = eval_affine(image, 100, "center")  # 100 rows: no vertical shift
    assert same[1, 2] == pytest.approx(0.0) and same[0, 2] == pytest.approx(-10.0)
    x, y = object_center(image)
    assert abs(x - 60.5) < 3 and abs(y - 50) < 3
    out = build_eval_transform(64, "object")(sample)
    cx, cy = out.affine @ np.array([60.0, 50.0, 1.0])
    assert abs(cx - 31.5) < 3 and abs(cy - 31.5) < 3
    with pytest.raises(ValueError, match="sample"):
        eval_affine(image, 64, "label")
    with pytest.raises(ValueError, match="center"):
        build_eval_transform(64, "random")
    labelled = build_eval_transform(64, "label")(sample)
    _check_together(labelled, 1.0)
    np.testing.assert_array_equal(
        warp_image(image, eval_affine(image, 64, "center"), 64),
        build_eval_transform(64)(sample).image,
    )
