"""End-to-end conventions, proven with oracles.

An oracle turns a sample's compact training targets (or the geometry it reads from the image)
into network outputs. Decoded with :mod:`sgdn.decoding`, mapped back to original
pixels through the inverse of the input affine, and scored with :mod:`sgdn.metric`, an oracle
must score 100 %: every step between (geometry -> labels -> transforms -> compact targets ->
decoding -> mapping back -> metric) agrees on x = column, y = row, angles counter-clockwise on
screen with unit vector ``(cos t, -sin t)``, and ``theta`` pointing at the single-finger apex.

A round trip alone cannot see an error that the forward and the backward map share (a mirrored
angle rule warps the label wrongly and maps the prediction back "right"), so the direction
tests check the decoded angle in the *network-input* frame against the scene's geometry as
the warped image shows it.

The oracle is :mod:`oracles`; this file holds the synthetic scenes through every pipeline,
``test_integration_oracle_datasets.py`` Cornell and Jacquard data,
``test_integration_oracle_detector.py`` the detector on a non-square image and
``test_integration_oracle_direction.py`` the direction of the single finger.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from oracles import SYNTH, SYNTH_BASE, make_batch, oracle_predictions, synth_scene_samples, truth_of
from sgdn.config import AugmentConfig
from sgdn.data.affine import similarity_affine
from sgdn.data.sample import GroundTruth, Sample
from sgdn.data.transforms import build_eval_transform, build_train_transform
from sgdn.data.warp import apply_affine
from sgdn.geometry import angle_difference
from sgdn.metric import MetricSettings, evaluate_predictions, grasp_is_correct


@pytest.fixture(scope="module")
def synth_scenes() -> list[Sample]:
    return synth_scene_samples()


def test_every_labelled_synthetic_direction_has_a_ground_truth_rectangle(synth_scenes):
    """A label pixel's direction is a grasp the metric accepts: some rectangle of that angle
    lies within the label radius plus the rectangle spacing. (Rectangles used to be thinned
    from the first feasible centre of a bar on, skipping an isolated feasible run of centres
    whose labels then had no rectangle: an oracle was scored wrong there.)"""
    reach = SYNTH.label_radius_px + SYNTH.rect_spacing_px * SYNTH.scale + 1.0
    for s in synth_scenes:
        rows, cols = np.nonzero(s.label.confidence & ~s.label.any_angle)
        for row, col in zip(rows, cols, strict=True):
            for angle in s.label.angles[:, row, col]:
                if not np.isfinite(angle):
                    continue
                same = angle_difference(s.rectangles[:, 2], angle, "directional") < 1e-3
                near = np.hypot(s.rectangles[same, 0] - col, s.rectangles[same, 1] - row)
                assert near.size and near.min() <= reach, (s.image_id, col, row, angle)


def check_every_peak(batch: dict, samples: list[Sample], truth: dict | None = None) -> None:
    """Every decoded peak (up to 20 per image), mapped back, is right, and some of them would
    be wrong turned by pi (one-directional labels: the check sees the direction)."""
    truth = truth or truth_of(samples)
    ids = [s.image_id for s in samples]
    predictions, _ = oracle_predictions(batch, ids, SYNTH_BASE, top_k=20)
    strict = MetricSettings(angle_threshold_deg=10.0)  # decoding error is <= 5 degrees
    wrong, directional = [], 0
    for image_id in ids:
        assert predictions[image_id], f"{image_id}: no peak"
        for g in predictions[image_id]:
            if not grasp_is_correct(g, truth[image_id], strict):
                wrong.append((image_id, g))
            directional += not grasp_is_correct(g.flipped(), truth[image_id], strict)
    assert not wrong, wrong[:3]
    assert directional >= 2, "no one-directional grasp decoded: the check cannot see a flip"


@pytest.mark.parametrize(("size", "crop", "scale"), [(96, "center", 0.75), (80, "object", 1.0)])
def test_oracle_scores_everything_on_synthetic_scenes_through_the_eval_transform(
    synth_scenes, size, crop, scale
):
    transform = build_eval_transform(size, crop, scale)
    batch = make_batch([transform(s) for s in synth_scenes])
    ids = [s.image_id for s in synth_scenes]
    predictions, _ = oracle_predictions(batch, ids, SYNTH_BASE)
    result = evaluate_predictions(predictions, truth_of(synth_scenes))
    assert result["settings"]["angle_mode"] == "directional"
    assert result["accuracy"] == 1.0, result["per_image"]
    check_every_peak(batch, synth_scenes)


@pytest.mark.parametrize(
    ("degrees", "zoom", "hflip"), [(37, 1.15, False), (37, 0.9, True), (200, 1.1, True)]
)
def test_oracle_through_rotation_zoom_and_flip_matches_the_original_directions(
    synth_scenes, degrees, zoom, hflip
):
    size = 96
    affine = similarity_affine(
        (63.5, 63.5), ((size - 1) / 2, (size - 1) / 2), math.radians(degrees), zoom, hflip
    )
    views = [apply_affine(s, affine, size) for s in synth_scenes]
    batch = make_batch(views)
    ids = [s.image_id for s in synth_scenes]
    predictions, network = oracle_predictions(batch, ids, SYNTH_BASE)
    assert evaluate_predictions(predictions, truth_of(synth_scenes))["accuracy"] == 1.0
    check_every_peak(batch, synth_scenes)
    # the view's own labels agree with its own (mapped) rectangles, not only after the round trip
    view_truth = {v.image_id: GroundTruth(v.rectangles, True) for v in views}
    assert evaluate_predictions(network, view_truth)["accuracy"] == 1.0


def test_oracle_through_the_random_train_transform(synth_scenes):
    cfg = AugmentConfig(crop_size=96, zoom_range=(0.8, 1.2), hflip=True, translate_px=6.0)
    transform = build_train_transform(cfg)
    rng = np.random.default_rng(5)
    views = [transform(s, rng) for s in synth_scenes]
    flips = [np.linalg.det(v.affine[:, :2]) < 0 for v in views]
    assert any(flips) and not all(flips)
    batch = make_batch(views)
    ids = [s.image_id for s in synth_scenes]
    predictions, _ = oracle_predictions(batch, ids, SYNTH_BASE)
    assert evaluate_predictions(predictions, truth_of(synth_scenes))["accuracy"] == 1.0
