"""Openings that clear the object (sgdn.detect.opening): cross-sections by hand, the detector's
``opening`` setting, and the held-out Jacquard scenes that motivated it."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from tests.test_detect_detector import BrightSpotModel, make_detector, spot_image

from sgdn.detect.opening import (
    DEFAULT_OPENING,
    OPENINGS,
    clear_fingers,
    clear_object,
    cross_section,
    fingers_clear,
    fingertips,
)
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


def test_fingertips_by_hand():
    grasp = TriangleGrasp(50, 50, 0.0, 20.0, 16.0)
    assert np.allclose(fingertips(grasp, [20.0])[0], [[60, 50], [40, 42], [40, 58]])
    turned = TriangleGrasp(31, 17, 2.2, 24.0, 16.0)
    assert np.allclose(fingertips(turned, [24.0])[0], turned.vertices())  # the triangle's own
    up = TriangleGrasp(50, 50, math.pi / 2, 20.0, 16.0)  # apex up the screen (row - 10)
    assert np.allclose(fingertips(up, [20.0, 30.0]), [[[50, 40], [42, 60], [58, 60]],
                                                      [[50, 35], [42, 65], [58, 65]]])  # fmt: skip


def dumbbell(wall_to: int | None = None, rows=(10, 86)) -> np.ndarray:
    """Depth of an object 20 px wide (columns 60..79) through its middle rows 45..55 and 40 px
    wide (columns 50..89) in rows 30..44 and 56..69, and optionally a wall in columns
    30..``wall_to`` (``rows``)."""
    mask = np.zeros((96, 128), bool)
    mask[45:56, 60:80] = True
    mask[30:45, 50:90] = mask[56:70, 50:90] = True
    if wall_to is not None:
        mask[rows[0] : rows[1], 30 : wall_to + 1] = True
    return np.where(mask, 0.75, 0.8).astype(np.float32)


def test_clear_fingers_moves_the_base_fingers_off_the_object():
    """Closing along the rows (theta = 0) through the narrow middle: the centre line crosses
    20 px, but the base fingers (d = 20, 10 px above and below) land on the 40 px wide parts.
    A fingertip is a disc of radius 2 (0.1 d), sampled at its centre and 8 rim points: the base
    fingers at column 70 - w / 2 are clear when rint(72 - w / 2) <= 49, first at w = 46 (45
    puts the rim on rint(49.5) = 50); the apex at 70 + 23 is off the middle."""
    grasp = TriangleGrasp(70, 50, 0.0, 12.0, 20.0, 0.9)
    assert clear_object([grasp], dumbbell())[0].width == 20  # the centre line only
    (cleared,) = clear_fingers([grasp], dumbbell(), (96, 128))
    assert cleared.width == 46
    assert (cleared.x, cleared.y, cleared.theta, cleared.score) == (70, 50, 0.0, 0.9)
    # a wall in columns 30..40 leaves room between it and the object: the same width
    assert clear_fingers([grasp], dumbbell(wall_to=40))[0].width == 46
    # a wall up to column 47: clear only beyond it (w >= 86), over the limit 2 * 20 + d = 60,
    # so the centre-line width stays; also where the wall runs to the image's top and bottom
    # (not the object's foreground, but still no place for a fingertip)
    assert clear_fingers([grasp], dumbbell(wall_to=47))[0].width == 20
    assert clear_fingers([grasp], dumbbell(wall_to=47, rows=(0, 96)))[0].width == 20
    assert clear_fingers([grasp], dumbbell(wall_to=40, rows=(0, 96)))[0].width == 46
    # the object 2 px from the left border: the base fingers would clear it off the image,
    # where nothing is known to be free, so the width stays
    shifted = TriangleGrasp(22, 50, 0.0, 12.0, 20.0, 0.9)
    assert clear_fingers([shifted], dumbbell()[:, 48:])[0].width == 20
    wide = TriangleGrasp(70, 50, 0.0, 50.0, 20.0, 0.9)
    assert clear_fingers([wide], dumbbell()) == [wide]  # already clear
    beside = TriangleGrasp(110, 80, 0.0, 10.0, 20.0, 0.5)
    assert clear_fingers([beside], dumbbell()) == [beside]  # nothing under its fingers
    assert clear_fingers([grasp], None) == [grasp]
    assert clear_fingers([grasp], np.zeros((96, 128), np.float32)) == [grasp]  # no table
    with pytest.raises(ValueError, match="does not match the image"):
        clear_fingers([grasp], dumbbell(), (48, 64))


def test_detector_opening_setting():
    depth = box_on_table()  # the spot of spot_image() is at (70, 50), on the box
    line = make_detector(BrightSpotModel(), opening="depth")
    widened = line.detect(spot_image(), depth=depth)
    network = make_detector(BrightSpotModel(), opening="network")
    assert network.detect(spot_image(), depth=depth).best.width == pytest.approx(30)
    assert widened.best.width == 40  # the box, 40 px along the model's 90 degrees
    assert make_detector(BrightSpotModel()).detect(spot_image()).best.width == (
        pytest.approx(30)
    )  # no depth, no change
    found = make_detector(BrightSpotModel()).detect(spot_image(), depth=depth).best
    assert found == clear_fingers(network.detect(spot_image()).grasps, depth)[0]
    assert found.width > 40  # the apex at 20 px from the centre sat on the box's edge
    with pytest.raises(ValueError, match="opening must be one of"):
        make_detector(BrightSpotModel(), opening="wide")


def test_eval_cli_takes_the_opening(tmp_path):
    from sgdn.cli import build_parser

    args = build_parser().parse_args(
        ["eval", "--checkpoint", "c.pt", "--data", "synth:2:0:64", "--opening", "network"]
    )
    assert args.opening == "network"
    assert build_parser().parse_args(
        ["serve", "--checkpoint", "c.pt", "--opening", "fingers"]
    ).opening == ("fingers")
    sim = build_parser().parse_args(["sim", "--checkpoint", "c.pt", "--opening", "depth"])
    assert sim.opening == "depth"
    from sgdn.sim.policies import CANDIDATES

    assert sim.candidates == CANDIDATES  # sgdn sim's default is the policies' (a copy: light)
    assert sim.direction_floor is None  # the detector's default
    floor = build_parser().parse_args(["sim", "--checkpoint", "c.pt", "--direction-floor", "0.5"])
    assert floor.direction_floor == 0.5
    # the parsers take the choices from sgdn.config; no flag: the model's detect.opening
    action = next(a for a in build_parser()._subparsers._group_actions[0].choices["eval"]._actions
                  if a.dest == "opening")  # fmt: skip
    assert set(action.choices) == set(OPENINGS) and action.default is None
    assert (
        build_parser()
        .parse_args(["predict", "--checkpoint", "c.pt", "--out", "p", "x.png"])
        .opening
        is None
    )
    assert make_detector(BrightSpotModel()).opening == DEFAULT_OPENING == "fingers"


def test_predict_and_serve_take_the_candidate_settings(tmp_path):
    from conftest import write_tiny_checkpoint
    from sgdn.cli import build_parser
    from sgdn.commands._options import detector_from_args

    checkpoint = str(write_tiny_checkpoint(tmp_path / "tiny.pt", num_angle_bins=12, seed=0))
    given = ["--candidates", "5", "--clearance-px", "2.5", "--direction-floor", "0.3"]
    args = build_parser().parse_args(
        ["predict", "--checkpoint", checkpoint, "--out", "p", "x.png", *given]
    )
    detector = detector_from_args(args)
    assert (detector.candidates, detector.clearance_px, detector.direction_floor) == (5, 2.5, 0.3)
    plain = detector_from_args(
        build_parser().parse_args(["predict", "--checkpoint", checkpoint, "--out", "p", "x.png"])
    )
    assert (plain.candidates, plain.clearance_px) == (1, 0.0)  # the paper's point by default
    assert plain.direction_floor == make_detector(BrightSpotModel()).direction_floor
    serve = build_parser().parse_args(["serve", "--checkpoint", checkpoint, *given])
    assert (serve.candidates, serve.clearance_px, serve.direction_floor) == (5, 2.5, 0.3)


def test_real_jacquard_ball_is_cleared_from_its_depth(jacquard_samples):
    """The football of the Jacquard samples (held out in the object-wise splits; a width head
    trained on the other objects opened 0 to 132 px on it): a 1 px grasp at a labelled centre
    widens to the ball's cross-section, 0.55 to 1 times the labelled opening (Jacquard's
    openings leave about a third of clearance)."""
    from sgdn.data import open_dataset

    dataset = open_dataset(f"jacquard:{jacquard_samples}")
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
    detector = make_detector(BrightSpotModel(), crop="object")
    shared = detector.detect([spot_image(), spot_image()], depth=[depth, depth])
    assert len(calls) == 2  # one table fit per image, used by the object crop and the openings
    make_detector(BrightSpotModel(), crop="center").detect(spot_image(), depth=depth)
    assert len(calls) == 3  # centre crop: the openings alone fit it, once
    crop = crops.eval_affine(spot_image(), 64, "object", depth=depth)
    network = make_detector(BrightSpotModel(), crop="object", opening="network")
    alone = clear_fingers(network.detect(spot_image(), depth=depth).grasps, depth)  # found anew
    for detection in shared:
        assert np.allclose(detection.affine, crop)
        assert detection.best.width == alone[0].width > 40  # cleared as in the test above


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


def test_fingers_clear_by_hand():
    """The dumbbell's grasp opened to 46 px: its base fingers at column 47 - c for a clearance
    of c px a side (discs of radius 2) keep off a wall in columns 30..40 while rint(45 - c) > 40,
    so up to c = 4."""
    grasp = TriangleGrasp(70, 50, 0.0, 46.0, 20.0, 0.9)
    depth = dumbbell(wall_to=40)
    for clearance, clear in ((0.0, True), (4.0, True), (5.0, False)):
        assert fingers_clear([grasp], depth, None, None, clearance).tolist() == [clear]
    narrow = replace(grasp, width=20.0)  # base fingers on the object's wide parts
    assert fingers_clear([grasp, narrow], depth).tolist() == [True, False]
    assert fingers_clear([narrow], None).tolist() == [True]  # nothing known to be in the way
    edge = replace(grasp, x=15.0)  # the apex clear, base fingers off the image's left edge
    assert fingers_clear([edge], dumbbell()).tolist() == [False]


def two_spots(height=96, width=128):
    """A bright spot at (40, 48) and a dimmer one at (90, 48), neither clipped (one peak each)."""
    rows, cols = np.mgrid[0:height, 0:width]
    bright = 180 * np.exp(-((cols - 40) ** 2 + (rows - 48) ** 2) / 18.0)
    dim = 140 * np.exp(-((cols - 90) ** 2 + (rows - 48) ** 2) / 18.0)
    grey = np.clip(40 + np.maximum(bright, dim), 0, 255).astype(np.uint8)
    return np.repeat(grey[:, :, None], 3, axis=2)


def test_candidates_put_grasps_with_clear_fingertips_first():
    image = two_spots()
    plain = make_detector(BrightSpotModel(), opening="network")
    first = plain.detect(image).best
    assert abs(first.x - 40) <= 1.5  # the most confident point
    depth = np.full(image.shape[:2], 0.8, np.float32)
    col, row = np.rint(fingertips(first, [first.width])[0, 0]).astype(int)  # its apex finger
    depth[row - 3 : row + 4, col - 3 : col + 4] = 0.75  # a block where it would land
    assert plain.detect(image, depth=depth).best == first  # candidates=1: the paper's rule
    checked = make_detector(BrightSpotModel(), opening="network", candidates=5)
    best = checked.detect(image, depth=depth).best
    assert abs(best.x - 90) <= 1.5 and fingers_clear([best], depth).tolist() == [True]
    assert checked.detect(image).best == first  # no depth: nothing to check against
    both = checked.detect(image, depth=depth, top_k=2).grasps
    assert [round(g.x / 50) for g in both] == [2, 1]  # the clear one first, then the other
    with pytest.raises(ValueError, match="candidates must be"):
        make_detector(BrightSpotModel(), candidates=0)
    with pytest.raises(ValueError, match="clearance_px must be"):
        make_detector(BrightSpotModel(), clearance_px=-1.0)


class TwoWayModel(BrightSpotModel):
    """:class:`BrightSpotModel` (90 degrees, p = 0.99) with 270 degrees possible (p = 0.27)."""

    def forward(self, images):
        outputs = super().forward(images)
        outputs.angle[:, 27] = -1.0  # class 27 of 36 = 270 degrees
        return outputs


def test_candidates_check_the_less_likely_directions_too():
    """The likely direction's apex lands on a block; turned by pi (a 27 % class) the apex goes
    the other way and the base fingers, d / 2 to either side, miss the block: that grasp is
    taken, with the point's likely direction still its ``angles``."""
    image = spot_image()
    plain = make_detector(TwoWayModel(), opening="network")
    first = plain.detect(image).best
    assert first.theta == pytest.approx(math.pi / 2)
    depth = np.full(image.shape[:2], 0.8, np.float32)
    col, row = np.rint(fingertips(first, [first.width])[0, 0]).astype(int)  # its apex finger
    depth[row - 3 : row + 4, col - 3 : col + 4] = 0.75
    checked = make_detector(TwoWayModel(), opening="network", candidates=5)
    result = checked.detect(image, depth=depth)
    assert result.best.theta == pytest.approx(3 * math.pi / 2)
    assert abs(result.best.x - first.x) <= 2 and result.best.y == first.y  # the spot (2 px wide)
    assert fingers_clear([result.best], depth).tolist() == [True]
    assert result.angles[0] == pytest.approx((math.pi / 2,))  # the likely directions
    likely_only = make_detector(TwoWayModel(), opening="network", candidates=5, direction_floor=0.5)
    assert likely_only.detect(image, depth=depth).best.theta == pytest.approx(math.pi / 2)
    for floor in (-0.1, 1.0):
        with pytest.raises(ValueError, match="direction_floor must be"):
            make_detector(TwoWayModel(), direction_floor=floor)


def test_candidates_fit_the_table_once(monkeypatch):
    """Centre crop (no foreground from the crop): the openings and the fingertip check share one
    table fit per image."""
    import sgdn.data.crops as crops

    calls = []
    found_once = crops._depth_mask
    monkeypatch.setattr(
        crops, "_depth_mask", lambda *a, **k: calls.append(1) or found_once(*a, **k)
    )
    image = two_spots()
    depth = np.full(image.shape[:2], 0.8, np.float32)
    depth[30:40, 30:40] = 0.75
    make_detector(BrightSpotModel(), candidates=5).detect(image, depth=depth)
    assert len(calls) == 1
