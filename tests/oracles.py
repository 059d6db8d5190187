"""The oracle of the end-to-end convention tests (``test_integration_oracle*.py``): a sample's
compact training targets turned into the network outputs that reproduce them, decoded and
mapped back to original pixels; the synthetic scenes those tests share."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from sgdn.data.affine import invert_affine, map_grasp
from sgdn.data.pipeline import sample_to_tensors
from sgdn.data.sample import GroundTruth, Sample
from sgdn.data.synth import SynthConfig, SynthDataset
from sgdn.decoding import best_grasps, peak_grasps
from sgdn.encoding import encode_width, expand_angle_targets
from sgdn.geometry import TriangleGrasp
from sgdn.model import GraspOutputs

K = 36
SCENE = 128
SYNTH = SynthConfig(image_size=SCENE, max_objects=3, wall_prob=0.6, near_prob=0.6)
SYNTH_BASE = SYNTH.gripper_px().base_px  # the gripper's base in original pixels


def oracle_outputs(batch: dict, k: int = K, peaked: bool = False) -> GraspOutputs:
    """Logits that reproduce the targets: confidence +-12, angle classes +-10, exact width.

    ``peaked`` adds each grasp pixel's distance to the region border to its confidence, so the
    best pixel lies in the middle of a region instead of on its first row (ties), and prefers
    pixels with at most two label angles (one rectangle's ``theta`` and ``theta + pi``): where
    regions of different rectangles overlap, the label's width is their mean (the authors'
    format keeps one width per pixel), which matches neither rectangle.
    """
    grasp = batch["confidence"].float()
    logit = 12.0 * (2.0 * grasp - 1.0)
    if peaked:
        import cv2

        inside = [
            cv2.distanceTransform(g.numpy().astype(np.uint8), cv2.DIST_L2, 3)
            for g in batch["confidence"]
        ]
        unmixed = ((~torch.isnan(batch["angles"])).sum(dim=1) <= 2).float()
        depth = torch.from_numpy(np.stack(inside)).clamp(max=12.0)
        # grasp pixels: logits 1 ... 7, below float32 saturation of the sigmoid
        logit = torch.where(grasp > 0, 1.0 + 3.0 * unmixed + 0.25 * depth, logit)
    return GraspOutputs(
        torch.stack([torch.zeros_like(logit), logit], dim=1),
        20.0 * expand_angle_targets(batch["angles"], batch["any_angle"], k) - 10.0,
        encode_width(batch["width"].float()).unsqueeze(1),
    )


def make_batch(samples: list[Sample]) -> dict:
    """Labelled, transformed samples as one batch of the compact-target contract."""
    items = [sample_to_tensors(s, i) for i, s in enumerate(samples)]
    return torch.utils.data.default_collate(items)


def zoom_of(affine) -> float:
    return math.sqrt(abs(np.linalg.det(np.asarray(affine, np.float64)[:, :2])))


def oracle_predictions(
    batch: dict,
    ids: list[str],
    base_px: float,
    peaked: bool = False,
    top_k: int = 1,
) -> tuple[dict[str, list[TriangleGrasp]], dict[str, list[TriangleGrasp]]]:
    """``(in original pixels, in network-input pixels)`` per image id, best first.

    The network-input base is the gripper's ``base_px`` (original pixels) times the zoom, so the
    mapped-back base must come out as ``base_px`` again.
    """
    outputs = oracle_outputs(batch, peaked=peaked)
    original, network = {}, {}
    for i, image_id in enumerate(ids):
        one = GraspOutputs(*(t[i : i + 1] for t in outputs))
        affine = batch["affine"][i].double().numpy()  # original pixel -> input pixel
        base = base_px * zoom_of(affine)
        if top_k == 1:
            found = [g for g in best_grasps(one, base=base) if g is not None]
        else:
            found = peak_grasps(one, top_k, base=base)[0]
        back = invert_affine(affine)
        network[image_id] = found
        original[image_id] = [map_grasp(g, back) for g in found]
        for g in original[image_id]:
            assert g.base == pytest.approx(base_px, rel=1e-4)
    return original, network


def flipped(predictions: dict[str, list[TriangleGrasp]]) -> dict[str, list[TriangleGrasp]]:
    return {i: [g.flipped() for g in gs] for i, gs in predictions.items()}


def synth_scene_samples() -> list[Sample]:
    """The 8 synthetic scenes the oracle tests share (walls and near objects: many
    one-directional labels)."""
    dataset = SynthDataset(8, seed=11, cfg=SYNTH)
    return [dataset[i] for i in range(len(dataset))]


def truth_of(samples: list[Sample]) -> dict[str, GroundTruth]:
    return {s.image_id: s.ground_truth() for s in samples}
