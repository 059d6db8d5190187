"""Labels: the authors' text format, rectangles to regions, compact targets (round trips)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sgdn.data.labels import (
    RegionRule,
    label_from_rectangles,
    label_to_targets,
    read_label_file,
    targets_to_label,
    write_label_file,
)
from sgdn.data.sample import GraspLabel


def _angles_at(label: GraspLabel, row: int, col: int) -> list[float]:
    return sorted(float(a) for a in label.angles[:, row, col] if np.isfinite(a))


def test_read_three_modes_and_union(tmp_path):
    path = tmp_path / "pcd0100Label.txt"
    path.write_text(
        "1 2 30\n"  # unconstrained
        "3.0 4.0 1.5 20\n"  # one direction
        "5 6 0.5 3.641593 40\n"  # two directions
        "5 6 2.0 60\n"  # union at the same pixel, width = mean (40 + 60) / 2
    )
    label = read_label_file(path, (8, 10))
    assert label.num_pixels == 3
    assert label.any_angle[1, 2] and label.width[1, 2] == 30
    assert _angles_at(label, 1, 2) == []
    assert _angles_at(label, 3, 4) == pytest.approx([1.5])
    assert _angles_at(label, 5, 6) == pytest.approx([0.5, 2.0, 3.641593], abs=1e-6)
    assert label.width[5, 6] == pytest.approx(50.0)


@pytest.mark.parametrize(
    "text, message",
    [("1 2\n", ":1:"), ("0 0 10\n1 2 x 3\n", ":2:"), ("0 0 10\n9 0 10\n", "outside")],
)
def test_read_errors_name_file_and_line(tmp_path, text, message):
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(ValueError, match=message) as info:
        read_label_file(path, (8, 8))
    assert "bad.txt" in str(info.value)


def test_write_read_round_trip(tmp_path):
    label = GraspLabel.empty(6, 7)
    label.confidence[1, 1] = 1
    label.any_angle[1, 1] = True
    label.width[1, 1] = 25
    label.confidence[2, 3] = 1
    label.angles[0, 2, 3] = 4.0
    label.width[2, 3] = 33.5
    label.confidence[4, 5] = 1
    label.angles[:3, 4, 5] = [1.0, 1.0 + math.pi, 0.2]
    label.width[4, 5] = 41
    path = write_label_file(tmp_path / "x" / "aLabel.txt", label)
    text = path.read_text().splitlines()
    assert "1 1 25.0000" in text
    assert len([t for t in text if t.startswith("4 5 ")]) == 2  # a pair and a single
    back = read_label_file(path, (6, 7))
    np.testing.assert_array_equal(back.confidence, label.confidence)
    np.testing.assert_array_equal(back.any_angle, label.any_angle)
    np.testing.assert_allclose(back.width, label.width, atol=1e-3)
    for row, col in [(2, 3), (4, 5)]:
        assert _angles_at(back, row, col) == pytest.approx(_angles_at(label, row, col), abs=1e-5)


def test_region_rule_thin_strip_and_both_directions():
    # horizontal opening (angle 0) of 40 px, jaw 10 px, centred at (x=20, y=15)
    rect = np.array([[20.0, 15.0, 0.0, 40.0, 10.0]])
    label = label_from_rectangles(rect, (30, 40), region=RegionRule(0.15, 3.0, 1.0))
    rows, cols = np.nonzero(label.confidence)
    # thickness along x = max(3, 6) = 6 -> |x - 20| <= 3 -> columns 17..23; jaw |y - 15| <= 5
    assert cols.min() == 17 and cols.max() == 23
    assert rows.min() == 10 and rows.max() == 20
    assert _angles_at(label, 15, 20) == pytest.approx([0.0, math.pi], abs=1e-6)
    assert label.width[15, 20] == pytest.approx(40.0)
    directional = label_from_rectangles(rect, (30, 40), directional=True)
    assert _angles_at(directional, 15, 20) == pytest.approx([0.0])


def test_sparse_labels_get_thicker_strips():
    """Below ``sparse_below`` rectangles an image's strips are ``sparse_opening_fraction`` of the
    opening thick: 0.3 of 40 px = 12 -> |x - 20| <= 6, columns 14..26 (0.15: 17..23)."""
    rect = np.array([[20.0, 15.0, 0.0, 40.0, 10.0]])
    rule = RegionRule(0.15, 3.0, 1.0, sparse_opening_fraction=0.3, sparse_below=3)
    for count, (first, last) in ((1, (14, 26)), (2, (14, 26)), (3, (17, 23)), (5, (17, 23))):
        label = label_from_rectangles(rect.repeat(count, 0), (30, 40), region=rule)
        cols = np.nonzero(label.confidence)[1]
        assert (cols.min(), cols.max()) == (first, last), count
    assert RegionRule(0.15).for_count(1) == RegionRule(0.15)  # no sparse fraction: unchanged
    from sgdn.config import load_config

    data = load_config(None, ["data.region_sparse_opening_fraction=0.3"]).data
    assert RegionRule.from_config(data).for_count(19).opening_fraction == 0.3
    assert RegionRule.from_config(data).for_count(20).opening_fraction == 0.15
    with pytest.raises(ValueError, match="region_sparse_opening_fraction must be in"):
        load_config(None, ["data.region_sparse_opening_fraction=1.5"])


def test_rotated_rectangle_strip_follows_the_jaw():
    # opening along 90 deg (up on screen): the strip runs horizontally (along the jaw)
    rect = np.array([[20.0, 20.0, math.pi / 2, 40.0, 20.0]])
    label = label_from_rectangles(rect, (40, 40))
    rows, cols = np.nonzero(label.confidence)
    assert cols.max() - cols.min() == 20 and rows.max() - rows.min() == 6


def test_overlap_unions_angles_and_overflow_is_counted():
    rects = np.array([[10.0, 10.0, a, 20.0, 8.0] for a in (0.0, 0.5, 1.0)])
    label, dropped = label_from_rectangles(rects, (20, 20), return_dropped=True)
    # centre pixel: 6 distinct angles, 4 slots -> 2 dropped there
    assert _angles_at(label, 10, 10) == pytest.approx(
        sorted([0.0, math.pi, 0.5, 0.5 + math.pi]), abs=1e-6
    )
    assert dropped >= 2
    same, dropped_same = label_from_rectangles(
        rects[:1].repeat(3, 0), (20, 20), return_dropped=True
    )
    assert dropped_same == 0 and len(_angles_at(same, 10, 10)) == 2


def test_a_full_pixel_never_keeps_half_of_a_two_way_grasp():
    from sgdn.data.labels import LabelBuilder

    builder = LabelBuilder((4, 4))
    builder.add([1], [1], [0.3], 10.0)  # one-way
    builder.add([1], [1], [1.0, 1.0 + math.pi], 10.0)  # two-way: 3 of 4 slots used
    builder.add([1, 2], [1, 2], [2.0, 2.0 + math.pi], 10.0)  # no room for both at (1, 1)
    label = builder.finish()
    assert _angles_at(label, 1, 1) == pytest.approx(sorted([0.3, 1.0, 1.0 + math.pi]), abs=1e-6)
    assert _angles_at(label, 2, 2) == pytest.approx([2.0, 2.0 + math.pi], abs=1e-6)
    assert builder.num_dropped == 2  # both directions of the grasp that did not fit


def test_targets_round_trip_and_sizes():
    rects = np.array([[30.0, 20.0, 0.3, 35.0, 12.0], [50.0, 40.0, 2.0, 60.0, 20.0]])
    label = label_from_rectangles(rects, (64, 80))
    label.any_angle[5, 5] = True
    label.confidence[5, 5] = 1
    label.width[5, 5] = 12.0
    targets = label_to_targets(label)
    assert targets["confidence"].dtype == np.uint8 and targets["confidence"].shape == (64, 80)
    assert targets["angles"].dtype == np.float16 and targets["angles"].shape == (4, 64, 80)
    assert targets["any_angle"].dtype == bool and targets["width"].dtype == np.float16
    back = targets_to_label(targets)
    np.testing.assert_array_equal(back.confidence, label.confidence)
    np.testing.assert_array_equal(back.any_angle, label.any_angle)
    np.testing.assert_allclose(back.width, label.width, atol=0.125)
    finite = np.isfinite(label.angles)
    np.testing.assert_array_equal(np.isfinite(back.angles), finite)
    diff = np.abs(
        np.mod(back.angles[finite] - label.angles[finite] + math.pi, 2 * math.pi) - math.pi
    )
    assert diff.max() < 0.005
    nbytes = sum(v.nbytes for v in label_to_targets(GraspLabel.empty(320, 320)).values())
    assert nbytes <= 2 * 1024 * 1024  # host-to-device budget minus the image
