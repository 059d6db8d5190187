"""GraspDetector maps back on a non-square image with an off-centre object: a model that
reads a painted grasp, and the oracle of known inputs (``test_integration_oracle.py``)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch
from tests.test_detect_detector import make_detector

from oracles import (
    SYNTH_BASE,
    K,
    flipped,
    make_batch,
    oracle_outputs,
    synth_scene_samples,
    truth_of,
)
from sgdn.data.sample import GraspLabel, Sample
from sgdn.data.transforms import build_eval_transform
from sgdn.encoding import angle_to_bin, encode_width
from sgdn.geometry import angle_difference
from sgdn.metric import evaluate_predictions
from sgdn.model import GraspOutputs


@pytest.fixture(scope="module")
def synth_scenes() -> list[Sample]:
    return synth_scene_samples()


class MarkerOracle(torch.nn.Module):
    """Reads a grasp painted on the input: a red blob at the centre, a green one at the apex.

    Confidence peaks on the red blob; the angle class is the direction red -> green *as this
    input shows it*; the width is twice their distance (the apex is half the height away).
    """

    def forward(self, images: torch.Tensor) -> GraspOutputs:
        b, _, h, w = images.shape
        r, g, bl = images.unbind(1)
        red = (r - torch.maximum(g, bl)).clamp(min=0)
        green = (g - torch.maximum(r, bl)).clamp(min=0)
        rows, cols = torch.meshgrid(
            torch.arange(h, dtype=torch.float32),
            torch.arange(w, dtype=torch.float32),
            indexing="ij",
        )
        angle = torch.full((b, K, h, w), -10.0)
        width = torch.zeros(b, 1, h, w)
        for i in range(b):
            centre = [self._centroid(red[i], rows, cols)]
            apex = self._centroid(green[i], rows, cols)
            dx, dy = apex[0] - centre[0][0], apex[1] - centre[0][1]
            theta = math.atan2(-dy, dx)  # counter-clockwise on screen
            angle[i, angle_to_bin(theta, K)] = 10.0
            width[i] = encode_width(2.0 * math.hypot(dx, dy))
        confidence = torch.stack([torch.zeros_like(red), 40.0 * (red - 0.3)], dim=1)
        return GraspOutputs(confidence, angle, width)

    @staticmethod
    def _centroid(weight, rows, cols) -> tuple[float, float]:
        weight = torch.where(weight > 0.3, weight, torch.zeros_like(weight))
        total = float(weight.sum())
        assert total > 0, "marker not in the network input"
        return float((weight * cols).sum()) / total, float((weight * rows).sum()) / total


def marker_scene(height=150, width=230, x=170.0, y=45.0, theta_deg=130.0, grasp_width=36.0):
    """A grey table, a dark object and the two markers of a grasp at ``(x, y)``."""
    rows, cols = np.mgrid[0:height, 0:width].astype(np.float64)
    image = np.full((height, width, 3), 128.0)
    obj = (np.abs(cols - x) < 20) & (np.abs(rows - y) < 14)
    image[obj] = (60, 60, 60)
    ax = x + grasp_width / 2 * math.cos(math.radians(theta_deg))
    ay = y - grasp_width / 2 * math.sin(math.radians(theta_deg))
    for (mx, my), colour in (((x, y), (1, 0, 0)), ((ax, ay), (0, 1, 0))):
        blob = np.exp(-((cols - mx) ** 2 + (rows - my) ** 2) / 8.0)[..., None]
        image = image * (1 - blob) + 255.0 * blob * np.array(colour)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


@pytest.mark.parametrize(
    ("crop", "scale", "top_k"), [("center", 0.5, 1), ("object", 1.0, 1), ("object", 0.75, 3)]
)
def test_detector_maps_a_painted_grasp_back_to_original_pixels(crop, scale, top_k):
    image = marker_scene()
    detector = make_detector(MarkerOracle(), 96, scale, base_px=20.0, crop=crop)
    result = detector.detect(image, top_k=top_k)
    best = result.best
    assert result.image_size == (150, 230)
    assert (best.x, best.y) == pytest.approx((170.0, 45.0), abs=1.0 / scale)
    assert math.degrees(angle_difference(best.theta, math.radians(130.0), "directional")) < 6
    assert best.width == pytest.approx(36.0, abs=1.5 / scale)
    assert best.base == 20.0  # the gripper's d in original pixels, whatever the resize
    apex_x, apex_y = best.apex
    assert (apex_x, apex_y) == pytest.approx(
        (170 + 18 * math.cos(math.radians(130)), 45 - 18 * math.sin(math.radians(130))), abs=2.5
    )
    assert result.angles[0][0] == pytest.approx(best.theta)


class LookupOracle(torch.nn.Module):
    """Returns the oracle outputs of known inputs (keyed by the exact uint8 input image)."""

    def __init__(self, table: dict[bytes, GraspOutputs]) -> None:
        super().__init__()
        self.table = table

    def forward(self, images: torch.Tensor) -> GraspOutputs:
        keys = [
            torch.round(x * 255).to(torch.uint8).permute(1, 2, 0).contiguous().numpy().tobytes()
            for x in images
        ]
        missing = sum(k not in self.table for k in keys)
        assert not missing, f"{missing} inputs differ from the evaluation transform's"
        outs = [self.table[k] for k in keys]
        return GraspOutputs(*(torch.cat(parts) for parts in zip(*outs, strict=True)))


def embed(sample: Sample, height: int, width: int, dx: int, dy: int) -> Sample:
    """``sample`` pasted at column ``dx``, row ``dy`` of a black ``height x width`` canvas."""
    h, w = sample.image.shape[:2]
    image = np.zeros((height, width, 3), np.uint8)
    image[dy : dy + h, dx : dx + w] = sample.image
    label = GraspLabel.empty(height, width)
    for name in ("confidence", "any_angle", "width"):
        getattr(label, name)[dy : dy + h, dx : dx + w] = getattr(sample.label, name)
    label.angles[:, dy : dy + h, dx : dx + w] = sample.label.angles
    rects = sample.rectangles + [dx, dy, 0, 0, 0]
    return replace(sample, image=image, label=label, rectangles=rects, depth=None, mask=None)


@pytest.mark.parametrize(("crop", "scale"), [("center", 0.5), ("object", 0.75)])
def test_detector_with_an_oracle_model_scores_everything(synth_scenes, crop, scale):
    size = 96
    scenes = [embed(s, 144, 224, 88, 10) for s in synth_scenes[:6]]
    transform = build_eval_transform(size, crop, scale)
    table = {}
    for s in scenes:
        view = transform(s)
        outputs = oracle_outputs(make_batch([view]))
        table[view.image.tobytes()] = outputs
    detector = make_detector(LookupOracle(table), size, scale, base_px=SYNTH_BASE, crop=crop)
    results = detector.detect([s.image for s in scenes])
    predictions = {s.image_id: r.grasps for s, r in zip(scenes, results, strict=True)}
    for grasps in predictions.values():
        assert grasps and grasps[0].base == pytest.approx(SYNTH_BASE, rel=1e-6)
    truth = truth_of(scenes)
    assert evaluate_predictions(predictions, truth)["accuracy"] == 1.0
    assert evaluate_predictions(flipped(predictions), truth)["accuracy"] < 1.0
