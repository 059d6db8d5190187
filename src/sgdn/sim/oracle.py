"""The geometric labeller as a grasp oracle, and the test for one-directional scenes.

The oracle sees the true object mask and the depth (:func:`sgdn.data.labeller.label_from_mask`
with the simulated gripper in pixels at the table), keeps the labelled grasps that stay
feasible with the gripper's pre-grasp margin, and ranks them: first those where both base
fingers meet the object as they close (three contacts; a thin object can slip between the two
base fingers otherwise), then by the distance of the grasp centre to the centre of its
object's mask (the least torque when lifting).

A layout is **one-way** when the synthetic generator's own labels for it (the labels the demo
model learns from) hold grasps and every one of them is one-directional: the single finger
and the two-finger base cannot be swapped anywhere, so a policy that ignores the grasp's
direction fails on it (:func:`layout_is_one_way`). A one-way trial also asks it of the rendered
scene (:attr:`OracleGrasps.one_way`, :func:`sgdn.sim.runner.prepare_scene`).

Pixels: ``x`` = column, ``y`` = row; ``theta`` radians counter-clockwise on screen towards
the single finger; widths in pixels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from sgdn.data.labeller import feasible_grasps, label_from_mask, occupancy_from
from sgdn.data.sample import GraspLabel
from sgdn.data.synth import SynthConfig, generate_scene
from sgdn.geometry import TriangleGrasp
from sgdn.gripper import GripperPixels
from sgdn.sim.scene import synth_config
from sgdn.sim.settings import SimSettings


@dataclass(frozen=True)
class OracleGrasps:
    """Feasible grasps ``(N, 4)`` ``[x, y, theta, opening]`` best first, their object ids
    ``(N,)``, and whether each is also feasible turned by ``pi``."""

    grasps: np.ndarray
    object_ids: np.ndarray
    reversible: np.ndarray

    @property
    def one_way(self) -> bool:
        return len(self.grasps) > 0 and not bool(self.reversible.any())

    def best(self, base_px: float) -> TriangleGrasp | None:
        if len(self.grasps) == 0:
            return None
        x, y, theta, opening = self.grasps[0]
        return TriangleGrasp(x, y, theta, opening, base=base_px)


def gripper_pixels(settings: SimSettings) -> GripperPixels:
    """The simulated gripper in pixels at the table (:meth:`sgdn.gripper.Gripper.in_pixels`),
    as the labeller models it: a parallel gripper's jaw is a base of ``jaw_width_m`` (both of
    its sides are then checked, see :func:`oracle_grasps`). The clearance (opening beyond the
    object) is the synthetic labels' at this image size, so the oracle and the demo model open
    alike."""
    ppm = settings.pixels_per_metre
    grip = settings.gripper
    synth = SynthConfig(image_size=settings.camera.image_size).gripper_px()
    pixels = grip.in_pixels(ppm, clearance_px=synth.clearance_px)
    if grip.kind == "parallel":
        pixels = replace(pixels, base_px=grip.jaw_width_m * ppm)
    return pixels


def oracle_grasps(mask: np.ndarray, depth: np.ndarray, settings: SimSettings) -> OracleGrasps:
    """The oracle's feasible grasps on the true ``mask`` (object ids) and ``depth`` (metres)."""
    gripper = gripper_pixels(settings)
    _, rects = label_from_mask(mask, depth, gripper)
    if len(rects) == 0:
        return OracleGrasps(np.zeros((0, 4)), np.zeros(0, np.int64), np.zeros(0, bool))
    occupancy = occupancy_from(mask, depth)
    centres, thetas = rects[:, :2], rects[:, 2]
    openings = rects[:, 3] + 2 * settings.gripper.pregrasp_margin_m * settings.pixels_per_metre
    cols = np.clip(np.rint(centres[:, 0]).astype(int), 0, mask.shape[1] - 1)
    rows = np.clip(np.rint(centres[:, 1]).astype(int), 0, mask.shape[0] - 1)
    ids = occupancy[rows, cols]
    keep = np.zeros(len(rects), bool)
    flip = np.zeros(len(rects), bool)
    for target in np.unique(ids[ids > 0]):
        mine = ids == target
        for out, turn in ((keep, 0.0), (flip, math.pi)):
            out[mine] = feasible_grasps(
                occupancy, int(target), centres[mine], thetas[mine] + turn, openings[mine], gripper
            )
    if settings.gripper.kind == "parallel":  # both jaws are base-like: either way round
        keep &= flip
    meets = _base_meets(occupancy, ids, centres, thetas, openings, gripper.base_px)
    order = _rank(centres[keep], ids[keep], meets[keep], mask)
    grasps = np.column_stack([centres, np.mod(thetas, 2 * math.pi), rects[:, 3]])[keep][order]
    return OracleGrasps(grasps, ids[keep][order], flip[keep][order])


def _base_meets(occupancy, ids, centres, thetas, openings, base_px: float) -> np.ndarray:
    """Whether both base fingers, closing along ``theta`` over the whole opening, meet the
    grasp's own object (``ids``) in ``occupancy`` (``[row, col]``; outside counts as free)."""
    u = np.stack([np.cos(thetas), -np.sin(thetas)], axis=1)
    n = np.stack([u[:, 1], -u[:, 0]], axis=1)
    base_mid = centres - u * (openings / 2)[:, None]
    travel = np.linspace(0.0, 1.0, 48)[None, :, None] * openings[:, None, None]
    meets = np.ones(len(centres), bool)
    height, width = occupancy.shape
    for side in (1.0, -1.0):
        path = (base_mid + side * n * base_px / 2)[:, None, :] + u[:, None, :] * travel
        cols, rows = np.rint(path[..., 0]).astype(int), np.rint(path[..., 1]).astype(int)
        inside = (cols >= 0) & (cols < width) & (rows >= 0) & (rows < height)
        seen = np.where(inside, occupancy[rows.clip(0, height - 1), cols.clip(0, width - 1)], 0)
        meets &= np.any(seen == ids[:, None], axis=1)
    return meets


def _rank(centres: np.ndarray, ids: np.ndarray, meets: np.ndarray, mask: np.ndarray):
    """Indices best first: three-contact grasps first, then by the distance from the grasp
    centre to its object's mask centroid (stable)."""
    distance = np.zeros(len(centres))
    for target in np.unique(ids):
        rows, cols = np.nonzero(mask == target)
        centroid = np.array([cols.mean(), rows.mean()]) if rows.size else np.zeros(2)
        mine = ids == target
        distance[mine] = np.linalg.norm(centres[mine] - centroid, axis=1)
    return np.lexsort((distance, ~meets))


def reversible_pixels(label: GraspLabel, tolerance: float = 0.05) -> np.ndarray:
    """``bool [H, W]``: grasp pixels of a label that allow some direction and its turn by
    ``pi`` (two label angles ``tolerance`` radians from opposite, or any angle)."""
    grasp = label.confidence > 0
    angles = label.angles[:, grasp]  # (slots, grasp pixels); NaN compares False
    turned = np.abs(np.mod(angles[:, None] - angles[None, :], 2 * math.pi) - math.pi) < tolerance
    out = np.zeros(grasp.shape, bool)
    out[grasp] = turned.any(axis=(0, 1)) | label.any_angle[grasp]
    return out


def layout_is_one_way(seed: int, settings: SimSettings) -> bool:
    """Whether the generator's label of layout ``seed`` has grasp pixels and none of them
    allows both a direction and its opposite (module doc)."""
    label = generate_scene(seed, synth_config(settings)).label
    return bool(label.confidence.any()) and not reversible_pixels(label).any()
