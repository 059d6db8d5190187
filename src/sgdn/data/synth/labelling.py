"""The triangle label and directional rectangles of a synthetic scene, from its layout: the
geometric labeller's feasibility test (:func:`sgdn.data.labeller.feasible_grasps`) on grasps
that close across each bar or disc of an object."""

from __future__ import annotations

import math

import numpy as np

from sgdn.data.labeller import GraspLabelAccumulator, feasible_grasps, spread_directions
from sgdn.data.synth.config import SynthConfig
from sgdn.data.synth.shapes import Part
from sgdn.geometry import TWO_PI, direction, wrap_angle
from sgdn.gripper import GripperPixels


def label_scene(cfg: SynthConfig, objects, occupancy):
    gripper = cfg.gripper_px()
    acc = GraspLabelAccumulator(occupancy.shape, cfg.label_radius_px, gripper.base_px)
    spacing = max(1.0, cfg.rect_spacing_px * cfg.scale)
    for obj_id, _kind, parts in objects:
        for part in parts:
            if not part.graspable:
                continue
            if part.kind == "bar":
                _label_bar(acc, occupancy, obj_id, part, gripper, spacing)
            else:
                _label_disc(acc, occupancy, obj_id, part, gripper)
    return acc.finish()


def _label_bar(acc, occupancy, obj_id, part: Part, gripper: GripperPixels, spacing: float):
    """Centres along the bar axis; the grasp closes across the bar, in either direction."""
    margin = min(part.length / 2 - 1, 2 * gripper.finger_radius_px)
    s = np.arange(-part.length / 2 + margin, part.length / 2 - margin + 1e-9, 1.0)
    if s.size == 0:
        return
    centers = np.array([part.x, part.y]) + s[:, None] * direction(part.angle)
    opening = part.thickness + 2 * gripper.clearance_px
    thetas = [part.angle + math.pi / 2, part.angle - math.pi / 2]
    ok = [feasible_grasps(occupancy, obj_id, centers, t, opening, gripper) for t in thetas]
    per_center = [
        [wrap_angle(t) for t, f in zip(thetas, fs, strict=True) if f]
        for fs in zip(*ok, strict=True)
    ]
    acc.add_directions(centers, per_center, opening)
    step = max(1, int(round(spacing)))
    for theta, feasible in zip(thetas, ok, strict=True):
        idx = np.nonzero(feasible)[0]
        # every `step`-th centre of each run of feasible centres, so no labelled run (e.g. an
        # isolated feasible end of the bar) is left without a ground-truth rectangle
        new_run = np.diff(idx, prepend=-2) > 1
        run_start = np.maximum.accumulate(np.where(new_run, idx, 0))
        idx = idx[(idx - run_start) % step == 0]
        acc.add_rectangles(centers[idx], np.full(idx.size, theta), opening)


def _label_disc(acc, occupancy, obj_id, part: Part, gripper: GripperPixels, num: int = 16):
    """A round part closes from any side: unconstrained where all directions are feasible."""
    thetas = np.arange(num) * (TWO_PI / num)
    center = np.array([[part.x, part.y]])
    opening = 2 * part.radius + 2 * gripper.clearance_px
    ok = feasible_grasps(occupancy, obj_id, np.repeat(center, num, 0), thetas, opening, gripper)
    chosen = np.nonzero(ok)[0]
    if chosen.size == 0:
        return
    if chosen.size == num:
        acc.add_any_angle(center, opening)
    else:
        acc.add_directions(center, [spread_directions(thetas[chosen])], opening)
    acc.add_rectangles(np.repeat(center, chosen.size, 0), thetas[chosen], opening)
