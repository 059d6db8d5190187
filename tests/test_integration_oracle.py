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
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from sgdn.config import AugmentConfig
from sgdn.data.affine import invert_affine, map_grasp, similarity_affine
from sgdn.data.labeller import (
    OBSTACLE,
    GraspLabelAccumulator,
    feasible_grasps,
    label_from_mask,
)
from sgdn.data.pipeline import sample_to_tensors, sample_with_label
from sgdn.data.sample import GraspLabel, GroundTruth, Sample
from sgdn.data.synth import SynthConfig, SynthDataset
from sgdn.data.transforms import build_eval_transform, build_train_transform
from sgdn.data.warp import apply_affine, warp_image
from sgdn.decoding import best_grasps, peak_grasps
from sgdn.detect.detector import GraspDetector
from sgdn.encoding import angle_to_bin, encode_width, expand_angle_targets
from sgdn.geometry import TriangleGrasp, angle_difference, direction
from sgdn.gripper import GripperPixels
from sgdn.metric import MetricSettings, evaluate_predictions, grasp_is_correct
from sgdn.model import GraspOutputs

K = 36
SCENE = 128
SYNTH = SynthConfig(image_size=SCENE, max_objects=3, wall_prob=0.6, near_prob=0.6)
SYNTH_BASE = SYNTH.gripper_px().base_px  # the gripper's base in original pixels
JACQUARD = Path(__file__).resolve().parents[2] / "shared" / "data" / "jacquard-samples"


# --------------------------------------------------------------------------------------------
# The oracle: compact targets -> network outputs -> grasps in original pixels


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


@pytest.fixture(scope="module")
def synth_scenes() -> list[Sample]:
    dataset = SynthDataset(8, seed=11, cfg=SYNTH)
    return [dataset[i] for i in range(len(dataset))]


def _truth(samples: list[Sample]) -> dict[str, GroundTruth]:
    return {s.image_id: s.ground_truth() for s in samples}


# --------------------------------------------------------------------------------------------
# 1. Oracle outputs score 100 % through every pipeline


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
    truth = truth or _truth(samples)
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
    result = evaluate_predictions(predictions, _truth(synth_scenes))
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
    assert evaluate_predictions(predictions, _truth(synth_scenes))["accuracy"] == 1.0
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
    assert evaluate_predictions(predictions, _truth(synth_scenes))["accuracy"] == 1.0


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
    if not JACQUARD.is_dir():
        pytest.skip(f"real Jacquard scenes not found at {JACQUARD}")
    from sgdn.data.jacquard import JacquardDataset

    dataset = JacquardDataset(JACQUARD, depth="none")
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


# --------------------------------------------------------------------------------------------
# 2. GraspDetector maps back on a non-square image with an off-centre object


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
    detector = GraspDetector(MarkerOracle(), input_size=96, crop=crop, scale=scale, base_px=20.0)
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
    detector = GraspDetector(
        LookupOracle(table), input_size=size, crop=crop, scale=scale, base_px=SYNTH_BASE
    )
    results = detector.detect([s.image for s in scenes])
    predictions = {s.image_id: r.grasps for s, r in zip(scenes, results, strict=True)}
    for grasps in predictions.values():
        assert grasps and grasps[0].base == pytest.approx(SYNTH_BASE, rel=1e-6)
    truth = _truth(scenes)
    assert evaluate_predictions(predictions, truth)["accuracy"] == 1.0
    assert evaluate_predictions(flipped(predictions), truth)["accuracy"] < 1.0


# --------------------------------------------------------------------------------------------
# 3. Direction: the single finger goes where there is little room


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
