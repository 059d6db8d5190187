"""Synthetic scenes and the geometric three-finger labeller."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sgdn.data import open_dataset
from sgdn.data.labeller import OBSTACLE, feasible_grasps, refine_rectangles
from sgdn.data.synth import BASIC_TYPES, SynthConfig, SynthDataset, generate_scene
from sgdn.gripper import GripperPixels


def _bar_scene(slot: bool = False, wall_row: int | None = None):
    """A horizontal bar (rows 45..54, cols 30..89); below it optionally a wall from
    ``wall_row`` down, with a 16 px slot (cols 52..67) under the bar's middle when ``slot``."""
    occ = np.zeros((120, 120), np.int32)
    occ[45:55, 30:90] = 1
    if wall_row is not None:
        occ[wall_row:, :] = OBSTACLE
        if slot:
            occ[wall_row:, 52:68] = 0
    return occ


def test_feasibility_rules_by_hand():
    g = GripperPixels(base_px=40, finger_radius_px=3, max_opening_px=150, clearance_px=6)
    up, down = math.pi / 2, 3 * math.pi / 2  # apex above / below the bar (y points down)
    centre = [[60.0, 49.5]]
    free = _bar_scene()
    assert feasible_grasps(free, 1, centre, [up], [22.0], g)[0]
    assert feasible_grasps(free, 1, centre, [down], [22.0], g)[0]
    # opening narrower than the bar: fingertips land on the object
    assert not feasible_grasps(free, 1, centre, [up], [8.0], g)[0]
    # too wide for the gripper
    assert not feasible_grasps(free, 1, centre, [up], [160.0], g)[0]
    # the wrong target id: the closing motion meets another object
    assert not feasible_grasps(free, 2, centre, [up], [22.0], g)[0]
    # a wall 3 px below the bar with a 16 px slot: the single finger fits into the slot, the
    # two base fingers (40 px apart) do not -> one direction only
    slotted = _bar_scene(slot=True, wall_row=58)
    assert feasible_grasps(slotted, 1, centre, [down], [22.0], g)[0]  # apex below, base above
    assert not feasible_grasps(slotted, 1, centre, [up], [22.0], g)[0]  # base below: blocked
    # without the slot neither side below has room
    assert not feasible_grasps(_bar_scene(wall_row=58), 1, centre * 2, [down, up], 22.0, g).any()
    # a wall far enough away leaves both directions
    assert feasible_grasps(_bar_scene(wall_row=70), 1, centre * 2, [down, up], 22.0, g).all()


def test_refine_symmetric_rectangles_to_directions():
    slotted = _bar_scene(slot=True, wall_row=58)
    rects = np.array([[60.0, 49.5, math.pi / 2, 22.0, 20.0]])
    out = refine_rectangles(rects, slotted, GripperPixels())
    assert out.shape == (1, 5) and out[0, 2] == pytest.approx(3 * math.pi / 2)
    assert len(refine_rectangles(rects, _bar_scene())) == 2


def test_scenes_are_deterministic_and_consistent():
    cfg = SynthConfig(image_size=128, max_objects=3)
    a, b = generate_scene(7, cfg), generate_scene(7, cfg)
    np.testing.assert_array_equal(a.image, b.image)
    np.testing.assert_array_equal(a.rectangles, b.rectangles)
    assert not np.array_equal(a.image, generate_scene(8, cfg).image)
    assert a.image.shape == (128, 128, 3) and a.depth.shape == (128, 128) and a.directional
    for k in range(10):
        s = generate_scene(k, cfg)
        assert len(s.rectangles) > 0 and s.label.num_pixels > 0
        assert np.all((s.rectangles[:, 2] >= 0) & (s.rectangles[:, 2] < 2 * math.pi))
        for x, y, theta, _w, _j in s.rectangles:
            r, c = int(round(y)), int(round(x))
            assert s.label.confidence[r, c] == 1
            angles = s.label.angles[:, r, c]
            angles = angles[np.isfinite(angles)]
            if not s.label.any_angle[r, c]:
                # bars: the rectangle's direction exactly; partly blocked discs keep 4 of
                # their feasible directions (22.5 deg apart), so one lies within 45 deg
                diff = np.abs(np.mod(angles - theta + math.pi, 2 * math.pi) - math.pi)
                assert diff.min() < 1e-3 or (len(angles) > 1 and diff.min() < math.pi / 4 + 0.01)
            assert s.depth[r, c] < cfg.camera_height_m - 0.01  # centres are on objects


def test_one_directional_labels_occur_with_walls():
    cfg = SynthConfig(image_size=160, object_types=("bar", "L", "T"), wall_prob=1.0, near_prob=1.0)
    counts = []
    for k in range(6):
        label = generate_scene(k, cfg).label
        slots = np.isfinite(label.angles).sum(axis=0)
        counts.append(int(((slots == 1) & (label.confidence > 0)).sum()))
    assert sum(counts) > 0


def test_synth_dataset_spec():
    data = open_dataset("synth:5:3:96")
    assert len(data) == 5 and data.cfg.image_size == 96
    truth = data.ground_truth(data.image_ids[2])
    assert truth.directional
    np.testing.assert_array_equal(truth.rectangles, data[2].rectangles)
    assert SynthDataset(5, 3, SynthConfig(image_size=96))[2].image_id == data.image_ids[2]
    with pytest.raises(ValueError, match="synth:N"):
        open_dataset("synth:abc")
    with pytest.raises(ValueError, match="object_types"):
        SynthConfig(object_types=("banana",))
    assert set(BASIC_TYPES) <= set(SynthConfig().object_types)
