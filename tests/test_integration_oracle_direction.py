"""Direction: the single finger goes where there is little room, in the labels and in the
decoded grasps of every view (``test_integration_oracle.py``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from oracles import flipped, make_batch, oracle_predictions
from sgdn.data.affine import similarity_affine
from sgdn.data.labeller import OBSTACLE, GraspLabelAccumulator, feasible_grasps, label_from_mask
from sgdn.data.sample import GraspLabel, Sample
from sgdn.data.warp import apply_affine, warp_image
from sgdn.geometry import TriangleGrasp, direction
from sgdn.gripper import GripperPixels
from sgdn.metric import MetricSettings, evaluate_predictions

BAR_AXIS_ROW = 71.5  # the bar of the wall scene: rows 67-76, columns 52-75


def wall_masks(with_wall: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Object mask (a horizontal bar, id 1) and wall mask of a 128 x 128 scene.

    The wall runs above the bar (rows 50-63, columns 20-107) except for a notch (columns
    52-76) over the bar: grasps closing across the bar (opening 10 + 2 * 6 px) put their
    fingers 11 px above / below its axis, so above the bar only the single finger fits (into
    the notch); the two-finger side (base d = 40 px) needs room that only the open side has.
    """
    mask = np.zeros((128, 128), np.int32)
    mask[67:77, 52:76] = 1
    wall = np.zeros((128, 128), bool)
    if with_wall:
        wall[50:64, 20:108] = True
        wall[50:64, 52:77] = False
    return mask, wall


def wall_scene(with_wall: bool = True) -> tuple[Sample, np.ndarray]:
    """The scene of :func:`wall_masks` labelled like synthetic bars (sgdn.data.synth): centres
    on the bar's axis, closing across it in either direction where
    :func:`sgdn.data.labeller.feasible_grasps` says the gripper fits."""
    mask, wall = wall_masks(with_wall)
    occupancy = np.where(wall, OBSTACLE, mask).astype(np.int32)
    gripper = GripperPixels()
    acc = GraspLabelAccumulator(mask.shape, 1.5, gripper.base_px)
    centres = np.stack([np.arange(56.0, 72.0), np.full(16, BAR_AXIS_ROW)], axis=1)
    opening = 10 + 2 * gripper.clearance_px
    per_centre: list[list[float]] = [[] for _ in centres]
    for theta in (math.pi / 2, 3 * math.pi / 2):
        ok = feasible_grasps(occupancy, 1, centres, theta, opening, gripper)
        for i in np.nonzero(ok)[0]:
            per_centre[i].append(theta)
        acc.add_rectangles(centres[ok][::2], np.full(ok.sum(), theta)[::2], opening)
    acc.add_directions(centres, per_centre, opening)
    label, rects = acc.finish()
    image = np.full((128, 128, 3), 110, np.uint8)
    image[mask > 0] = (230, 60, 40)
    image[wall] = (40, 40, 200)
    sample = Sample("wall", image, rects, mask=mask, directional=True, label=label)
    return sample, wall


def _label_directions(label: GraspLabel) -> np.ndarray:
    angles = label.angles[:, label.confidence > 0]
    return angles[np.isfinite(angles)]


def test_labeller_puts_the_single_finger_on_the_crowded_side():
    """sgdn.data.labeller: 'Directions where the two-finger side has no room but the single
    finger fits become one-directional labels'; the paper: 'the two-finger side requires more
    space than the single-finger side'. So theta (centre -> apex) points at the wall."""
    for with_wall in (False, True):
        mask, wall = wall_masks(with_wall)
        depth = np.full(mask.shape, 0.7, np.float32)
        depth[mask > 0] = 0.65
        depth[wall] = 0.6  # raised, outside the object mask: an obstacle
        label, rects = label_from_mask(mask, depth)
        angles = _label_directions(label)
        across = angles[np.abs(np.cos(angles)) < 0.26]  # closing across the bar (+-15 deg)
        assert across.size >= 10
        if with_wall:  # on screen "up" (sin > 0): towards the wall above the bar
            assert (np.sin(across) > 0).all()
        else:  # in the open both directions work
            assert (np.sin(across) > 0).any() and (np.sin(across) < 0).any()
    sample, _ = wall_scene()
    assert sample.label.num_pixels > 30
    np.testing.assert_allclose(_label_directions(sample.label), math.pi / 2, atol=1e-6)
    assert len(sample.rectangles) and (sample.rectangles[:, 2] == pytest.approx(math.pi / 2))
    free, _ = wall_scene(with_wall=False)
    assert sorted(set(np.round(_label_directions(free.label), 4))) == pytest.approx(
        [math.pi / 2, 3 * math.pi / 2], abs=1e-4
    )


def _towards_wall(grasp: TriangleGrasp, wall: np.ndarray) -> float:
    """Cosine between the grasp's apex direction and the direction to the wall's centroid."""
    rows, cols = np.nonzero(wall)
    to_wall = np.array([cols.mean() - grasp.x, rows.mean() - grasp.y])
    return float(direction(grasp.theta) @ to_wall / np.linalg.norm(to_wall))


@pytest.mark.parametrize(
    ("degrees", "zoom", "hflip"),
    [(0, 1.0, False), (37, 1.1, False), (200, 0.9, True), (0, 1, True)],
)
def test_decoded_apex_points_at_the_wall_in_every_view(degrees, zoom, hflip):
    sample, wall = wall_scene()
    affine = similarity_affine((63.5, 66.0), (47.5, 47.5), math.radians(degrees), zoom, hflip)
    view = apply_affine(sample, affine, 96)
    # where the wall is in the view, as the warped image shows it (OpenCV, not map_angles)
    view_wall = warp_image(wall.astype(np.uint8), affine, 96, nearest=True) > 0
    assert view_wall.sum() > 200
    batch = make_batch([view])
    original, network = oracle_predictions(batch, ["wall"], 40.0, top_k=5)
    assert len(network["wall"]) >= 2
    for seen, back in zip(network["wall"], original["wall"], strict=True):
        assert _towards_wall(seen, view_wall) > 0.8, "apex does not point at the wall in view"
        assert _towards_wall(back, wall) > 0.8, "apex does not point at the wall when mapped back"
        assert math.sin(back.theta) > 0.5
        # the apex lands in free space between bar and wall (the notch), in both frames
        for grasp, mask, wall_px in ((back, sample.mask, wall), (seen, view.mask, view_wall)):
            ax, ay = np.rint(grasp.apex).astype(int)
            assert mask[ay, ax] == 0 and not wall_px[ay, ax]
            cx, cy = np.rint([grasp.x, grasp.y]).astype(int)
            assert mask[cy, cx] == 1  # the centre is on the bar
    truth = {"wall": sample.ground_truth()}
    settings = MetricSettings(top_k=5)
    assert evaluate_predictions(original, truth, settings)["accuracy"] == 1.0
    assert evaluate_predictions(flipped(original), truth, settings)["accuracy"] == 0.0
