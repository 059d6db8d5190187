"""Openings that clear the object (sgdn.detect.opening): cross-sections by hand, the detector's
``opening`` setting, and the held-out Jacquard scenes that motivated it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from tests.conftest import JACQUARD_SAMPLES
from tests.test_detect_detector import BrightSpotModel, spot_image

from sgdn.detect.detector import GraspDetector
from sgdn.detect.opening import clear_object, cross_section
from sgdn.geometry import TriangleGrasp

BALL = "2f486f"  # prefix of the football's Jacquard object id


def bar_mask():
    """A 20 x 5 bar: columns 20..39, rows 10..14."""
    mask = np.zeros((30, 60), bool)
    mask[10:15, 20:40] = True
    return mask


def test_cross_section_counts_the_run_through_the_centre():
    mask = bar_mask()
    assert cross_section(mask, 30, 12, 0.0) == 20  # along the bar
    assert cross_section(mask, 30, 12, math.pi) == 20  # the same line
    assert cross_section(mask, 30, 12, math.pi / 2) == 5  # across it
    assert cross_section(mask, 20, 10, 0.0) == 20  # from its corner
    assert cross_section(mask, 5, 5, 0.0) == 0  # off the mask
    assert cross_section(mask, -3, 12, 0.0) == 0  # outside the image
    # 45 degrees through a 5-row bar: a line 5 * sqrt(2) = 7.07 px long, sampled every pixel
    assert cross_section(mask, 30, 12, math.pi / 4) == 7


def test_cross_section_bridges_small_gaps_only():
    mask = bar_mask()
    mask[10:15, 33:36] = False  # a 3-pixel hole: bridged
    assert cross_section(mask, 25, 12, 0.0) == 20
    mask[10:15, 32:37] = False  # a 5-pixel hole: the run ends before it
    assert cross_section(mask, 25, 12, 0.0) == 12  # columns 20..31
    assert cross_section(mask, 25, 12, 0.0, gap=5) == 20


def test_cross_section_of_a_rotated_bar():
    import cv2

    mask = np.zeros((200, 200), np.uint8)
    theta = math.radians(30)
    # a 60 x 12 bar centred on (100, 100), its long side along theta (y up on screen)
    box = cv2.boxPoints(((100.0, 100.0), (60.0, 12.0), -30.0))
    cv2.fillPoly(mask, [np.rint(box).astype(np.int32)], 1)
    assert cross_section(mask.astype(bool), 100, 100, theta) == pytest.approx(60, abs=2)
    assert cross_section(mask.astype(bool), 100, 100, theta + math.pi / 2) == pytest.approx(
        12, abs=2
    )


def box_on_table(shape=(96, 128), rows=(30, 70), cols=(60, 80), table=0.8, height=0.05):
    """Depth in metres: a table plane at ``table`` and a box ``height`` above it."""
    depth = np.full(shape, table, np.float32)
    depth[rows[0] : rows[1], cols[0] : cols[1]] = table - height
    return depth


def test_clear_object_widens_narrow_grasps_on_the_object_only():
    depth = box_on_table()
    across = math.pi / 2  # closing along the rows: the box is 40 px that way, 20 the other
    narrow = TriangleGrasp(70, 50, across, 10.0, 40.0, 0.9)
    wide = TriangleGrasp(70, 50, 0.0, 35.0, 40.0, 0.8)
    beside = TriangleGrasp(20, 20, across, 10.0, 40.0, 0.7)
    out = clear_object([narrow, wide, beside], depth, (96, 128))
    assert out[0].width == 40 and out[0].theta == narrow.theta and out[0].score == 0.9
    assert out[1] == wide  # already wider than the box's 20 px along theta = 0
    assert out[2] == beside  # not on the object
    assert clear_object([narrow], None) == [narrow]
    assert clear_object([narrow], np.zeros((96, 128), np.float32)) == [narrow]  # no table
    with pytest.raises(ValueError, match="does not match the image"):
        clear_object([narrow], depth, (48, 64))


def test_detector_opening_setting():
    depth = box_on_table()  # the spot of spot_image() is at (70, 50), on the box
    widened = GraspDetector(BrightSpotModel(), input_size=64).detect(spot_image(), depth=depth)
    network = GraspDetector(BrightSpotModel(), input_size=64, opening="network")
    assert network.detect(spot_image(), depth=depth).best.width == pytest.approx(30)
    assert widened.best.width == 40  # the box, 40 px along the model's 90 degrees
    assert GraspDetector(BrightSpotModel(), input_size=64).detect(spot_image()).best.width == (
        pytest.approx(30)
    )  # no depth, no change
    with pytest.raises(ValueError, match="opening must be one of"):
        GraspDetector(BrightSpotModel(), input_size=64, opening="wide")


def test_eval_cli_takes_the_opening(tmp_path):
    from sgdn.cli import build_parser

    args = build_parser().parse_args(
        ["eval", "--checkpoint", "c.pt", "--data", "synth:2:0:64", "--opening", "network"]
    )
    assert args.opening == "network"
    assert build_parser().parse_args(
        ["predict", "--checkpoint", "c.pt", "--out", "p", "x.png"]
    ).opening == ("depth")


@pytest.mark.skipif(not JACQUARD_SAMPLES.is_dir(), reason="needs ../shared/data/jacquard-samples")
def test_real_jacquard_ball_is_cleared_from_its_depth():
    """The football of the Jacquard samples (held out in the object-wise splits; a width head
    trained on the other objects opened 0 to 132 px on it): a 1 px grasp at a labelled centre
    widens to the ball's cross-section, 0.55 to 1 times the labelled opening (Jacquard's
    openings leave about a third of clearance)."""
    from sgdn.data import open_dataset

    dataset = open_dataset(f"jacquard:{JACQUARD_SAMPLES}")
    scenes = [k for k, i in enumerate(dataset.image_ids) if i.split("_", 1)[1].startswith(BALL)]
    assert len(scenes) == 5
    for k in scenes:
        sample = dataset[k]
        rects = sample.rectangles
        middle = np.median(rects[:, :2], axis=0)
        x, y, angle, opening, _ = rects[np.argmin(np.hypot(*(rects[:, :2] - middle).T))]
        grasp = TriangleGrasp(x, y, angle, 1.0, 40.0, 1.0)
        (cleared,) = clear_object([grasp], sample.depth, sample.image.shape[:2])
        assert 0.55 * opening <= cleared.width <= opening, (dataset.image_ids[k], opening)


def test_the_table_is_found_once_per_image_for_crop_and_openings(monkeypatch):
    import sgdn.data.crops as crops

    depth = box_on_table()
    calls = []
    found_once = crops._depth_mask
    monkeypatch.setattr(
        crops, "_depth_mask", lambda *a, **k: calls.append(1) or found_once(*a, **k)
    )
    detector = GraspDetector(BrightSpotModel(), input_size=64, crop="object")
    shared = detector.detect([spot_image(), spot_image()], depth=[depth, depth])
    assert len(calls) == 2  # one table fit per image, used by the object crop and the openings
    GraspDetector(BrightSpotModel(), input_size=64, crop="center").detect(spot_image(), depth=depth)
    assert len(calls) == 3  # centre crop: the openings alone fit it, once
    crop = crops.eval_affine(spot_image(), 64, "object", depth=depth)
    alone = clear_object(detector.detect(spot_image()).grasps, depth, depth.shape)  # found anew
    for detection in shared:
        assert np.allclose(detection.affine, crop)
        assert detection.best.width == 40 == alone[0].width  # the box, as in the test above


def test_table_surface_fit_matches_least_squares_and_survives_a_singular_system():
    from sgdn.data.crops import _fit_surface

    rng = np.random.default_rng(0)
    x, y = rng.uniform(-0.5, 0.5, (2, 500))
    rows = np.stack([np.ones_like(x), x, y, x * x, y * y, x * y], axis=1)
    values = rows @ np.array([0.7, 0.02, -0.01, 0.003, 0.001, -0.002]) + rng.normal(0, 1e-3, 500)
    expected = np.linalg.lstsq(rows, values, rcond=None)[0]
    assert np.allclose(_fit_surface(rows, values), expected, rtol=0, atol=1e-12)
    flat = np.repeat(rows[:1], 10, axis=0)  # ten copies of one row: the 6 x 6 system is singular
    least_norm = np.linalg.lstsq(flat, np.full(10, 0.7), rcond=None)[0]
    assert np.allclose(_fit_surface(flat, np.full(10, 0.7)), least_norm)
