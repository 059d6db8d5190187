"""Oracle outputs score 100 % on Cornell and Jacquard data (``test_integration_oracle.py``
says what an oracle proves): a hand-made Cornell fixture, and the real Jacquard sample scenes
with their masks."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from conftest import shared_data
from oracles import make_batch, oracle_predictions
from sgdn.data.pipeline import sample_with_label
from sgdn.data.sample import GroundTruth
from sgdn.data.transforms import build_eval_transform
from sgdn.geometry import angle_difference, direction
from sgdn.metric import MetricSettings, evaluate_predictions


def _cornell_corners(cx, cy, angle_deg, opening, jaw) -> np.ndarray:
    """Cornell vertices by hand: 0 -> 1 along the opening at ``angle_deg`` CCW on screen."""
    a = math.radians(angle_deg)
    ux, uy = math.cos(a) * opening / 2, -math.sin(a) * opening / 2
    nx, ny = math.sin(a) * jaw / 2, math.cos(a) * jaw / 2  # u turned -90 deg on screen
    return np.array(
        [
            [cx - ux - nx, cy - uy - ny],
            [cx + ux - nx, cy + uy - ny],
            [cx + ux + nx, cy + uy + ny],
            [cx - ux + nx, cy - uy + ny],
        ]
    )


def _write_cornell(root: Path) -> dict[str, float]:
    """Three Cornell images (240 x 320) with one or two rectangles each; the true angles."""
    import cv2

    scenes = {
        "pcd0100": [(200.0, 90.0, 30.0, 50.0, 20.0)],
        "pcd0101": [(120.0, 150.0, -60.0, 44.0, 18.0), (210.0, 140.0, 80.0, 60.0, 24.0)],
        "pcd0102": [(170.0, 110.0, 0.0, 40.0, 16.0)],
    }
    folder = root / "01"
    folder.mkdir(parents=True)
    for image_id, rects in scenes.items():
        image = np.full((240, 320, 3), 90, np.uint8)
        lines = []
        for cx, cy, angle, opening, jaw in rects:
            corners = _cornell_corners(cx, cy, angle, opening, jaw)
            cv2.fillPoly(image, [np.rint(corners).astype(np.int32)], (20, 200, 240))
            lines += [f"{x:.3f} {y:.3f}" for x, y in corners]
        cv2.imwrite(str(folder / f"{image_id}r.png"), image[:, :, ::-1])
        (folder / f"{image_id}cpos.txt").write_text("\n".join(lines) + "\n")
    return {image_id: math.radians(rects[0][2]) for image_id, rects in scenes.items()}


def test_oracle_on_a_cornell_fixture(tmp_path):
    from sgdn.data.cornell import CornellDataset

    angles = _write_cornell(tmp_path)
    dataset = CornellDataset(tmp_path, depth=False)
    samples = [sample_with_label(dataset[i]) for i in range(len(dataset))]
    transform = build_eval_transform(128, "center", 0.5)
    batch = make_batch([transform(s) for s in samples])
    predictions, _ = oracle_predictions(batch, dataset.image_ids, 40.0, peaked=True)
    truth = {i: dataset.ground_truth(i) for i in dataset.image_ids}
    result = evaluate_predictions(predictions, truth)
    assert result["settings"]["angle_mode"] == "symmetric"
    assert result["accuracy"] == 1.0, result["per_image"]
    # single-rectangle images: the decoded closing direction is the file's, modulo pi
    for image_id in ("pcd0100", "pcd0102"):
        (grasp,) = predictions[image_id]
        assert angle_difference(grasp.theta, angles[image_id]) < math.radians(6)
        x, y, angle, opening, jaw = truth[image_id].rectangles[0]
        offset = np.array([grasp.x - x, grasp.y - y])
        along, across = offset @ direction(angle), offset @ direction(angle + math.pi / 2)
        # inside the rectangle's grasp region: the thin strip across its middle (RegionRule)
        assert abs(along) <= max(3.0, 0.15 * opening) / 2 + 2.0  # +1 input px at scale 0.5
        assert abs(across) <= jaw / 2 + 2.0
        assert grasp.width == pytest.approx(opening, rel=0.03)


@pytest.fixture(scope="module")
def jacquard():
    """The real Jacquard sample scenes with their region labels (from the rectangles)."""
    from sgdn.data.jacquard import JacquardDataset

    dataset = JacquardDataset(shared_data("jacquard-samples"), depth="none")
    return dataset, [sample_with_label(dataset[i]) for i in range(len(dataset))]


# 1024 px images: the whole image at 256 px, or a label-free object crop of 512 px at 160 px
@pytest.mark.parametrize(
    ("size", "crop", "scale"), [(256, "center", 0.25), (160, "object", 0.3125)]
)
def test_oracle_on_real_jacquard_scenes(jacquard, size, crop, scale):
    dataset, samples = jacquard
    transform = build_eval_transform(size, crop, scale)
    batch = make_batch([transform(s) for s in samples])
    predictions, _ = oracle_predictions(batch, dataset.image_ids, 40.0, peaked=True)
    truth = {i: dataset.ground_truth(i) for i in dataset.image_ids}
    settings = MetricSettings(angle_mode="symmetric")
    result = evaluate_predictions(predictions, truth, settings)
    assert result["num_images"] == len(dataset) >= 20
    assert result["accuracy"] == 1.0, [i for i, ok in result["per_image"].items() if not ok]
    # Jacquard's clockwise degrees are negated: the un-negated angles fail
    mirrored = {i: GroundTruth(r.rectangles * [1, 1, -1, 1, 1], False) for i, r in truth.items()}
    assert evaluate_predictions(predictions, mirrored, settings)["accuracy"] < 0.9


def _fingers_off_object(x, y, theta, opening, mask) -> bool:
    """Whether both finger positions (centre +- opening / 2 along ``theta``) are off the mask
    while the centre is on it: a grasp that closes across the object."""
    points = np.array([x, y]) + np.outer([0.0, 0.5, -0.5], direction(theta) * opening)
    cols = np.clip(np.rint(points[:, 0]).astype(int), 0, mask.shape[1] - 1)
    rows = np.clip(np.rint(points[:, 1]).astype(int), 0, mask.shape[0] - 1)
    on = mask[rows, cols] > 0
    return bool(on[0] and not on[1] and not on[2])


def test_jacquard_rectangles_close_across_the_object(jacquard):
    """The loader's angle convention against the real masks: along the (negated) Jacquard
    angle the jaws lie off the object for most rectangles, along the mirrored one they do not."""
    _, samples = jacquard
    rows = [(r, s.mask) for s in samples for r in s.rectangles]
    across = np.mean([_fingers_off_object(*r[:4], m) for r, m in rows])
    mirror = np.mean([_fingers_off_object(r[0], r[1], -r[2], r[3], m) for r, m in rows])
    assert across >= 0.6 and across - mirror >= 0.2, (across, mirror)  # measured 0.70, 0.43
